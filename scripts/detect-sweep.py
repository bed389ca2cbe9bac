#!/usr/bin/env python3
"""Event-only detection against every distractor kind of `rotorcast synth`: for each kind a
synthetic dataset with 1–4 drones per sequence is generated, `detect` runs on it and
`detect-score` scores it from 0.1 s (after the first window). Prints one Markdown row per kind:
sequences, drones, F1 / precision / recall at IoU ≥ 0.5, mean IoU, ID switches (total and the
most on one track), detections touching a lamp, and the detector's speed.
Usage: scripts/detect-sweep.py [--bin target/release/rotorcast] [--work DIR] [--sequences N]
[--duration S] [--seed N]"""

from __future__ import annotations

import argparse
import csv
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

KINDS = {
    "none": [],
    "lamps 1-3": ["--lamps", "1-3"],
    "movers 1-3": ["--movers", "1-3"],
    "hot pixels 200 at 2-20 kHz": ["--hot-pixels", "200", "--hot-rate", "2000-20000"],
    "enter-leave": ["--enter-leave"],
    "all of them": ["--lamps", "1-3", "--movers", "1-3", "--hot-pixels", "200", "--hot-rate", "2000-20000", "--enter-leave"],
}


def run(cmd: list) -> subprocess.CompletedProcess:
    out = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"{' '.join(map(str, cmd))} failed ({out.returncode}):\n{out.stderr}")
    return out


def boxes_by_frame(path: Path) -> dict:
    """`coordinates.txt` lines → {k: [(x1, y1, x2, y2)]}."""
    out: dict = {}
    for line in path.read_text().splitlines():
        if ":" not in line:
            continue
        t, rest = line.split(":", 1)
        v = [float(s) for s in rest.split(",")[:4]]
        out.setdefault(round(float(t) / 0.0333333), []).append(v)
    return out


def overlaps(a, b) -> bool:
    return min(a[2], b[2]) > max(a[0], b[0]) and min(a[3], b[3]) > max(a[1], b[1])


def lamp_hits(seq: Path) -> int:
    """Detected boxes that overlap a lamp (lamps do not move: one box per lamp)."""
    lamps = []
    f = seq / "distractors.csv"
    if f.is_file():
        with f.open() as fh:
            lamps = [[float(r[c]) for c in ("x1", "y1", "x2", "y2")] for r in csv.DictReader(fh) if r["kind"] == "lamp"]
    det = boxes_by_frame(seq / "detections.txt")
    return sum(1 for bs in det.values() for b in bs for l in lamps if overlaps(b, l))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", type=Path, default=Path(__file__).resolve().parents[1] / "target/release/rotorcast")
    ap.add_argument("--work", type=Path, default=None, help="keep the datasets here (default: a temporary folder)")
    ap.add_argument("--sequences", type=int, default=8)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    work = a.work or Path(tempfile.mkdtemp(prefix="detect-sweep-"))
    print(f"{a.sequences} sequences of {a.duration:g} s per kind, 1-4 drones each, seed {a.seed}, frames from 0.1 s")
    print("| distractors | drones | gt boxes | F1 @0.5 | P | R | mean IoU | ID switches (max per track) | boxes on a lamp | lamp/mover/hot rejections | M events/s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for i, (kind, extra) in enumerate(KINDS.items()):
        root = work / f"kind{i}"
        if root.exists():
            shutil.rmtree(root)
        run([a.bin, "--quiet", "synth", "--out", root, "--sequences", a.sequences, "--duration", a.duration, "--drones", "1-4", "--seed", a.seed + i, *extra])
        det = run([a.bin, "detect", "--fred", root, "--split", "all"])
        rates = [float(m) for m in re.findall(r"([0-9.]+) M events/s", det.stderr)]
        hot = sum(int(m) for m in re.findall(r"rejected (\d+) hot pixels", det.stderr))
        flick = sum(int(m) for m in re.findall(r"(\d+) flicker discs", det.stderr))
        js = root / "score.json"
        run([a.bin, "--quiet", "detect-score", "--fred", root, "--split", "all", "--from-s", "0.1", "--json", js])
        s = json.loads(js.read_text())
        p = s["pooled"]
        t5 = next(t for t in p["thresholds"] if t["iou"] == 0.5)
        max_sw = max(next(t for t in q["thresholds"] if t["iou"] == 0.5)["max_id_switches_per_track"] for q in s["sequences"])
        drones = sum(q["gt_tracks"] for q in s["sequences"])
        lamp = sum(lamp_hits(root / q["id"]) for q in s["sequences"])
        speed = f"{min(rates):.1f}–{max(rates):.1f}" if rates else "-"
        print(f"| {kind} | {drones} | {p['gt_boxes']} | {t5['f1']:.3f} | {t5['precision']:.3f} | {t5['recall']:.3f} | {t5['mean_iou']:.3f} | "
              f"{t5['id_switches']} ({max_sw}) | {lamp} | {hot} hot px, {flick} flicker discs | {speed} |")
    if a.work is None:
        shutil.rmtree(work)


if __name__ == "__main__":
    main()
