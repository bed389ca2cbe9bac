#!/usr/bin/env python3
"""Event-only against annotated, on a synthetic dataset with ground truth: the RPM estimated on
`rotorcast detect`'s boxes against the RPM on the annotated boxes (median error against the true
mean rotor RPM), and the forecasts of `eval --boxes detections.txt` against plain `eval`, in one
table (forecasts on detected tracks are scored against the annotated future positions of the
drone each detected box overlaps, IoU >= 0.5). Usage: scripts/detect-vs-annotated.py DATASET [--bin target/release/rotorcast]
(DATASET from `rotorcast synth`, every sequence folder scored; `detect` is run first)."""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys
from pathlib import Path


def run(cmd: list) -> None:
    out = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if out.returncode not in (0, 3):
        sys.exit(f"{' '.join(map(str, cmd))} failed ({out.returncode}):\n{out.stderr}")


def boxes(path: Path) -> dict:
    """`coordinates.txt` lines → {(k, id): (x1, y1, x2, y2)}."""
    out = {}
    for line in path.read_text().splitlines():
        if ":" not in line:
            continue
        t, rest = line.split(":", 1)
        v = [s.strip() for s in rest.split(",")]
        k = round(float(t) / 0.033333)
        out[(k, int(float(v[4])) if len(v) > 4 else 0)] = tuple(map(float, v[:4]))
    return out


def iou(a, b) -> float:
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def rpm_rows(path: Path) -> dict:
    with path.open() as f:
        return {(int(r["k"]), int(r["track_id"])): float(r["rpm"]) for r in csv.DictReader(f) if r["rpm"]}


def truth_rpm(path: Path) -> dict:
    with path.open() as f:
        return {(int(r["k"]), int(r["track_id"])): float(r["mean_rpm"]) for r in csv.DictReader(f)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--bin", type=Path, default=Path(__file__).resolve().parents[1] / "target/release/rotorcast")
    a = ap.parse_args()
    b, root = a.bin, a.dataset
    seqs = sorted((d for d in root.iterdir() if (d / "coordinates.txt").is_file()), key=lambda d: int(d.name))
    run([b, "--quiet", "detect", "--fred", root, "--split", "all"])
    err_ann, err_det = [], []
    for d in seqs:
        truth = truth_rpm(d / "truth_rpm.csv")
        run([b, "--quiet", "rpm", "--sequence", d, "--out", d / "rpm_annotated.csv"])
        run([b, "--quiet", "rpm", "--events", d / "Event/events.raw", "--boxes", d / "detections.txt", "--out", d / "rpm_detected.csv"])
        for key, r in rpm_rows(d / "rpm_annotated.csv").items():
            if key in truth:
                err_ann.append(abs(r - truth[key]) / truth[key])
        # A detected box stands for the annotated drone it overlaps most (IoU >= 0.5) at its frame.
        ann = boxes(d / "coordinates.txt")
        by_frame: dict = {}
        for (k, tid), box in ann.items():
            by_frame.setdefault(k, []).append((tid, box))
        det = boxes(d / "detections.txt")
        for (k, did), r in rpm_rows(d / "rpm_detected.csv").items():
            best = max(((iou(det[(k, did)], box), tid) for tid, box in by_frame.get(k, [])), default=(0.0, None))
            if best[0] >= 0.5 and (k, best[1]) in truth:
                err_det.append(abs(r - truth[(k, best[1])]) / truth[(k, best[1])])
    methods = "linear,kalman,kalman-rpm,imm-ct"
    run([b, "--quiet", "eval", "--fred", root, "--split", "all", "--methods", methods, "--json", root / "eval_annotated.json"])
    run([b, "--quiet", "eval", "--fred", root, "--split", "all", "--methods", methods, "--boxes", "detections.txt", "--json", root / "eval_detected.json"])
    run([b, "--quiet", "detect-score", "--fred", root, "--split", "all", "--json", root / "detect_score.json"])
    ea = json.loads((root / "eval_annotated.json").read_text())["methods"]
    ed = json.loads((root / "eval_detected.json").read_text())["methods"]
    score = json.loads((root / "detect_score.json").read_text())
    t5 = next(t for t in score["pooled"]["thresholds"] if t["iou"] == 0.5)
    print(f"{len(seqs)} sequences of {root}; detection F1 {t5['f1']:.3f} at IoU >= 0.5 (P {t5['precision']:.3f}, "
          f"R {t5['recall']:.3f}, mean IoU {t5['mean_iou']:.3f}, {t5['id_switches']} ID switches)")
    print("| boxes | RPM frames | RPM median error | method | ADE 0.4 s | ADE 0.8 s | FDE 0.4 s | FDE 0.8 s | windows 0.4/0.8 |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, e, errs in (("annotated", ea, err_ann), ("detected", ed, err_det)):
        for m in methods.split(","):
            h4, h8 = e[m]["0.4"], e[m]["0.8"]
            print(f"| {name} | {len(errs)} | {100 * statistics.median(errs):.2f} % | {m} | {h4['ade']:.2f} | {h8['ade']:.2f} | "
                  f"{h4['fde']:.2f} | {h8['fde']:.2f} | {h4['windows']}/{h8['windows']} |")

if __name__ == "__main__":
    main()
