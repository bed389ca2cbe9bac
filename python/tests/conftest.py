"""Shared pieces of the Python module's tests: where the data and the command-line tool are."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

import rotorcast

REPO = Path(__file__).resolve().parents[2]
#: Small files vendored into the repository (tests/data/README.md says where they come from).
VENDORED = REPO / "tests" / "data"
#: The workplace's bigger fixtures: there in CI, perhaps not in a user's clone.
SHARED = REPO.parent / "shared" / "fixtures"


def shared(relative: str) -> Path:
    """A file of ../shared/fixtures; the test is skipped when it is absent, and fails when CI
    is set (CI always has the fixtures)."""
    path = SHARED / relative
    if not path.exists():
        if os.environ.get("CI"):
            pytest.fail(f"{path} is missing, and CI must have it")
        pytest.skip(f"{path} is absent (the workplace's shared fixtures)")
    return path


def headerless_geometry(tmp_path: Path) -> Path:
    """The vendored Gen4.1 street recording without its `% system_ID` line: a file whose header
    gives no geometry, where `geometry=` is required and taken as given."""
    data = (VENDORED / "gen41_street_evt3.raw").read_bytes()
    path = tmp_path / "no_geometry.raw"
    path.write_bytes(data.replace(b"% system_ID 48\n", b"", 1))
    return path


def cli_binary() -> Path:
    path = Path(os.environ.get("ROTORCAST_BIN", REPO / "target" / "release" / "rotorcast"))
    if not path.exists():
        pytest.fail(f"{path} is missing: build it with `cargo build --release` (python/test.sh does)")
    return path


def cli(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    """Run the command-line tool, returning its output as bytes."""
    out = subprocess.run([str(cli_binary()), *map(str, args)], capture_output=True)
    if check and out.returncode != 0:
        raise AssertionError(f"rotorcast {' '.join(map(str, args))}: exit {out.returncode}: {out.stderr.decode()}")
    return out


@pytest.fixture(scope="session")
def synth_root(tmp_path_factory) -> Path:
    """A small synthetic dataset: two sequences of 3 s with one or two drones each."""
    root = tmp_path_factory.mktemp("synth") / "data"
    return rotorcast.synth(root, sequences=2, seed=7, duration=3.0, drones="1-2")
