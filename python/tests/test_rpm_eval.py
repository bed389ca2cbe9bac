"""rotorcast.rpm / eval / synth against the command line, and how long calls behave (GIL,
Ctrl-C, errors)."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import rotorcast
from conftest import VENDORED, cli


def fmt(v: float, decimals: int) -> str:
    return "" if math.isnan(v) else f"{v:.{decimals}f}"


def csv_lines(table: rotorcast.RpmTable) -> list:
    """The rows of `table` formatted as `rotorcast rpm` writes rpm.csv (src/rpm/output.rs)."""
    names = table.dtype.names
    lines = [",".join(names)]  # the columns are the CSV's, in its order
    k = sum(1 for n in names if n.startswith("rotor") and n.endswith("_samples"))
    for r in table:
        cells = [str(r["k"]), f"{r['time_s']:.6f}", str(r["track_id"]), fmt(r["rpm"], 3), str(r["samples"])]
        if "confidence" in names:
            cells.append(fmt(r["confidence"], 4))
        if k:
            cells.append(str(r["rotors"]))
            for i in range(1, k + 1):
                if i <= r["rotors"]:
                    cells += [f"{r[f'rotor{i}_x']:.2f}", f"{r[f'rotor{i}_y']:.2f}", fmt(r[f"rotor{i}_rpm"], 3), str(r[f"rotor{i}_samples"])]
                else:
                    cells += ["", "", "", ""]
        lines.append(",".join(cells))
    return lines


@pytest.mark.parametrize("method,per_rotor", [("paper", False), ("refined", False), ("paper", True)])
def test_rpm_rows_equal_the_command_line_byte_for_byte(synth_root, method, per_rotor):
    seq = synth_root / "1"
    table = rotorcast.rpm(sequence=seq, method=method, per_rotor=per_rotor, backend="cpu")
    flags = ["--rpm-method", method] + (["--per-rotor"] if per_rotor else [])
    expected = cli("--backend", "cpu", "--quiet", "rpm", "--sequence", seq, *flags).stdout.decode().splitlines()
    assert len(table) == len(expected) - 1 > 50
    assert np.count_nonzero(~np.isnan(table["rpm"])) > len(table) // 2
    assert csv_lines(table) == expected
    assert table.stages.startswith("CPU stages")


def test_rpm_from_events_and_boxes_equals_rpm_from_the_sequence(synth_root):
    seq = synth_root / "0"
    a = rotorcast.rpm(sequence=seq, backend="cpu")
    b = rotorcast.rpm(events=seq / "Event" / "events.raw", boxes=seq / "coordinates.txt", backend="cpu", threads=1)
    assert len(a) > 50 and a.tobytes() == b.tobytes()  # NaN for NaN, bit for bit
    assert b.stages == "CPU stages, 1 threads"


def test_rpm_on_the_gpu_equals_the_cpu(synth_root):
    seq = synth_root / "1"
    try:
        gpu = rotorcast.rpm(sequence=seq, method="refined", per_rotor=True, backend="gpu")
    except rotorcast.Error as e:
        if "no GPU adapter" in str(e) and not __import__("os").environ.get("CI"):
            pytest.skip(str(e))
        raise
    cpu = rotorcast.rpm(sequence=seq, method="refined", per_rotor=True, backend="cpu")
    assert gpu.stages.startswith("GPU stages, adapter:")
    assert csv_lines(gpu) == csv_lines(cpu)


def test_rpm_errors_name_the_file_and_line(tmp_path, synth_root):
    boxes = tmp_path / "coordinates.txt"
    boxes.write_text("0.0: 10, 10, 40, 40, 1\n0.033333: ten, 10, 40, 40, 1\n")
    with pytest.raises(rotorcast.InputError) as err:
        rotorcast.rpm(events=VENDORED / "gen41_street_evt3.raw", boxes=boxes, backend="cpu")
    assert str(boxes) in str(err.value) and err.value.location == "line 2"
    with pytest.raises(rotorcast.InputError, match="rpm-method"):
        rotorcast.rpm(sequence=synth_root / "0", method="fourier", backend="cpu")
    with pytest.raises(rotorcast.InputError, match="no such folder|No such file"):
        rotorcast.rpm(sequence=tmp_path / "absent", backend="cpu")


def without_timings(report: dict) -> dict:
    """The report without what differs between two runs: times, and the process's command line
    (the provenance records the Python process that ran it)."""
    report = dict(report, provenance=dict(report["provenance"]))
    report.pop("timings_s")
    report["provenance"].pop("command_line")
    return report


def test_eval_returns_the_json_the_command_writes(synth_root, tmp_path):
    methods = "linear,kalman,kalman-rpm"
    got = rotorcast.eval(synth_root, split="all", methods=methods, backend="cpu", bootstrap=200)
    out = tmp_path / "eval.json"
    cli("--backend", "cpu", "--quiet", "eval", "--fred", synth_root, "--split", "all", "--methods", methods,
        "--bootstrap", "200", "--json", out)
    expected = json.loads(out.read_text())
    assert without_timings(got) == without_timings(expected)
    assert [s["id"] for s in got["sequences"]] == ["0", "1"]
    assert got["failed"] == []


def test_eval_paper_methods_and_failures_are_reported(synth_root, tmp_path):
    report = rotorcast.eval(sequence=synth_root / "0", backend="cpu")
    assert set(report["methods"]) == {"linear", "kalman", "kalman-rpm"}  # the paper's three
    assert report["sequences"][0]["unavailable"] == {} and report["sequences"][0]["frames"] > 80
    (tmp_path / "root" / "0").mkdir(parents=True)
    (tmp_path / "root" / "0" / "coordinates.txt").write_text("not a box\n")
    (tmp_path / "root" / "1").symlink_to(synth_root / "1")
    with pytest.warns(UserWarning, match="1 of 2 sequences failed"):
        report = rotorcast.eval(tmp_path / "root", split="all", methods="linear,kalman", backend="cpu")
    assert [f["id"] for f in report["failed"]] == ["0"]
    with pytest.raises(rotorcast.InputError, match="--methods"):
        rotorcast.eval(synth_root, split="all", methods="telepathy")


def test_synth_writes_a_dataset_the_command_reads(tmp_path):
    root = rotorcast.synth(tmp_path / "d", sequences=1, seed=3, duration=1.0, drones="2", noise_rate=1000.0)
    info = rotorcast.info(root / "0" / "Event" / "events.raw")
    assert info["format"] == "EVT3" and info["events"] > 10_000
    ids = {line.split(":")[1].split(",")[4].strip() for line in (root / "0" / "coordinates.txt").read_text().splitlines()}
    assert ids == {"1.0", "2.0"}  # FRED writes float ids
    with pytest.raises(rotorcast.InputError, match="not empty"):
        rotorcast.synth(root, sequences=1)


def test_long_calls_release_the_gil(synth_root):
    """While rpm runs on a worker thread, this thread keeps running Python."""
    ticks = 0
    done = threading.Event()

    def work():
        for _ in range(3):
            rotorcast.rpm(sequence=synth_root / "1", backend="cpu", method="refined")
        done.set()

    worker = threading.Thread(target=work)
    worker.start()
    while not done.is_set():
        ticks += 1
    worker.join()
    assert ticks > 10_000


def test_ctrl_c_stops_a_long_call_with_keyboard_interrupt(tmp_path):
    data = rotorcast.synth(tmp_path / "long", sequences=1, seed=1, duration=12.0, drones="3", noise_rate=2e6)
    seq = data / "0"
    script = textwrap.dedent(f"""
        import sys, time, rotorcast
        print("start", flush=True)
        t = time.monotonic()
        try:
            rotorcast.rpm(sequence={str(seq)!r}, backend="cpu", method="refined", per_rotor=True, threads=1)
            print("finished", time.monotonic() - t)
        except KeyboardInterrupt:
            print("interrupted", time.monotonic() - t)
        # The request is withdrawn: the next call runs to the end.
        print(len(rotorcast.read({str(seq / "Event" / "events.raw")!r}, t1=100_000)))
    """)
    # Time a whole uninterrupted run first, so the test knows the interrupt came mid-call.
    t = time.monotonic()
    rotorcast.rpm(sequence=seq, backend="cpu", method="refined", per_rotor=True, threads=1)
    whole = time.monotonic() - t
    assert whole > 1.5, f"the scene is too short to interrupt ({whole:.2f} s)"
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "start"
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    lines = out.split()
    assert lines[0] == "interrupted", out
    assert float(lines[1]) < 0.5 + whole / 2, f"stopped after {lines[1]} s of a {whole:.2f} s call"
    assert int(lines[2]) > 0
    assert proc.returncode == 0


def test_the_readme_example_runs_as_written(tmp_path):
    """The README's Python example, copied from the README and run in an empty folder."""
    from conftest import REPO

    readme = (REPO / "README.md").read_text()
    section = readme[readme.index("## Python (`import rotorcast`)"):]
    code = section[section.index("```python\n") + len("```python\n"):]
    code = code[:code.index("```")]
    assert "rotorcast.rpm(" in code and "savefig" in code
    out = subprocess.run([sys.executable, "-c", "import matplotlib; matplotlib.use('Agg')\n" + code],
                         cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert " events, dtype " in out.stdout
    assert (tmp_path / "rpm.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
