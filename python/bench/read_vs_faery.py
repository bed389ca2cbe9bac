"""rotorcast.read against faery, in the same run, on one EVT 3.0 file (BENCHMARKS.md,
"Python module"), and the peak memory of rotorcast.stream on it.

    python python/bench/read_vs_faery.py [FILE.raw]   # default: writes a 140 M-event synthetic file

Needs faery (`pip install faery`). Each reader is timed three times; the best run counts.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import faery
import numpy as np

import rotorcast


def best_of(n: int, fn):
    best, result = float("inf"), None
    for _ in range(n):
        t = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t)
    return best, result


def peak_rss_mb(code: str) -> float:
    """Peak resident memory of a new process running `code` (VmHWM: ru_maxrss would carry this
    process's peak across exec)."""
    script = code + "\nprint([int(l.split()[1]) / 1024 for l in open('/proc/self/status') if l.startswith('VmHWM')][0])"
    return float(subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout.split()[-1])


def main() -> None:
    if len(sys.argv) > 1:
        path = Path(sys.argv[1])
    else:
        root = Path(tempfile.mkdtemp()) / "data"
        # 20 s of 5 M events/s of noise plus one drone: about 140 M events.
        rotorcast.synth(root, sequences=1, seed=11, duration=20.0, drones="1", noise_rate=5e6, hot_pixels=0)
        path = root / "0" / "Event" / "events.raw"
    size = path.stat().st_size
    t_rc, ev = best_of(3, lambda: rotorcast.read(path, time_shift=False))
    n = len(ev)
    del ev
    t_fa, fa = best_of(3, lambda: faery.events_stream_from_file(path).to_array())
    # The two agree event for event on real camera files (the EVK4 fixture); on files written
    # by rotorcast's encoder faery reads a few vector words differently, so counts may differ.
    n_fa = len(fa)
    del fa
    base = peak_rss_mb("import rotorcast")
    streamed = peak_rss_mb(f"import rotorcast\nn = sum(len(c) for c in rotorcast.stream({str(path)!r}))")
    whole = peak_rss_mb(f"import rotorcast\nev = rotorcast.read({str(path)!r})")
    print(f"file {path} ({size / 1e6:.0f} MB, {n} events)")
    print(f"rotorcast.read   {t_rc:.3f} s  {n / t_rc / 1e6:7.1f} M events/s")
    print(f"faery to_array   {t_fa:.3f} s  {n_fa / t_fa / 1e6:7.1f} M events/s ({n_fa} events)")
    print(f"ratio            {t_fa / t_rc:.2f}x faery")
    print(f"peak RSS: after import {base:.0f} MB; stream (1 M-event chunks) {streamed:.0f} MB; "
          f"read (whole array, {n * 13 / 2**20:.0f} MiB) {whole:.0f} MB")


if __name__ == "__main__":
    main()
