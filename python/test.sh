#!/usr/bin/env bash
# The Python module's tests: install it into a virtual environment (the README's install line,
# `pip install ./python`) with pytest, then run them. The tests compare with the command-line
# tool, built here if it is not. ROTORCAST_VENV picks the environment (default target/python-venv).
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${ROTORCAST_VENV:-target/python-venv}"
python="${PYTHON:-python3}"
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
# matplotlib: the README's example, which a test runs as written.
"$venv/bin/python" -m pip install -q "numpy>=1.21" "pytest>=7" matplotlib
"$venv/bin/python" -m pip install -q ./python
echo "python/test.sh: module installed in ${SECONDS} s"
# `cargo test --release` has just built the tool; a build here would compile it again with other
# features (no dev-dependencies), so only a missing binary is built.
[ -x target/release/rotorcast ] || cargo build --release --bin rotorcast
cd python/tests
"../../$venv/bin/python" -m pytest -q -p no:cacheprovider -r s .
