#!/bin/bash
#SBATCH --job-name=rotorcast-eval
#SBATCH --cpus-per-task=16
#SBATCH --time=04:00:00
#SBATCH --output=logs/%x-%A_%a.out
# One shard of a whole-split evaluation per array task; re-submitting resumes where each stopped.
#   sbatch --array=0-7 scripts/fred-eval.sbatch FRED_ROOT SPLIT OUT_ROOT [extra eval options]
# then, once every task is done:
#   rotorcast merge OUT_ROOT/shard-* --json eval.json --csv eval.csv --plots plots/
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: sbatch --array=0-(N-1) $0 FRED_ROOT SPLIT OUT_ROOT [eval options]" >&2
  exit 2
fi
root=$1 split=$2 out=$3
shift 3
n=${SLURM_ARRAY_TASK_COUNT:?run as a job array: sbatch --array=0-7 ...}
i=${SLURM_ARRAY_TASK_ID:?run as a job array}
mkdir -p "$out"
# Exit 3 (some or all of this shard's sequences failed, the rest scored) is a finished shard:
# its folder records the failures, and merge lists them.
rc=0
rotorcast --threads "${SLURM_CPUS_PER_TASK:-1}" eval --fred "$root" --split "$split" --methods all \
  --shard "$i/$n" --out "$out/shard-$i" --resume "$@" || rc=$?
if [ "$rc" -eq 3 ]; then exit 0; fi
exit "$rc"
