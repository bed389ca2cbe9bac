#!/usr/bin/env bash
# Re-run the tuning behind the shipped defaults: `rotorcast tune` (default options) on FRED's
# canonical-train annotations of sequences 0 and 132 (vendored in tests/data), then compare with
# the shipped defaults (`tune --rounds 0` writes its starting config unchanged).
# Usage: scripts/retune-defaults.sh [OUT_DIR]   (needs `cargo build --release`)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
bin="$here/target/release/rotorcast"
out=${1:-$(mktemp -d)}
mkdir -p "$out/fred"
for s in 0 132; do
  mkdir -p "$out/fred/$s"
  cp "$here/tests/data/seq${s}_coordinates.txt" "$out/fred/$s/coordinates.txt"
done
printf '0/\n132/\n' > "$out/train.txt"
"$bin" tune --fred "$out/fred" --split "$out/train.txt" --out "$out/tuned.json"
"$bin" --quiet tune --rounds 0 --fred "$out/fred" --split "$out/train.txt" --out "$out/shipped.json" > /dev/null
if diff -u "$out/shipped.json" "$out/tuned.json"; then
  echo "The shipped defaults are what tune writes ($out/tuned.json)."
else
  echo "tune moved the defaults: the diff above is the change to make in src/track/." >&2
  exit 1
fi
