#!/bin/sh
# Regenerates the README's figures from `rotorcast demo --out` (seed 1, 4 sequences, every
# method). Run from the repository root after `cargo build --release`.
set -eu
R=${ROTORCAST:-target/release/rotorcast}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$R" --quiet demo --out "$tmp/demo" > /dev/null
for f in boxplot error_vs_horizon overlay_2_t1_k153 heatmap_0_t1_k120 rpm_2; do
  cp "$tmp/demo/plots/$f.png" docs/figures/
done
