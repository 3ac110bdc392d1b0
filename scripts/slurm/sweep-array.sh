#!/usr/bin/env bash
# A Monte-Carlo sweep as a Slurm job array: shard K of N runs as array task
# K (`imstwin sweep --shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT`),
# then a merge job that starts only when every shard succeeded
# (`--dependency=afterok`) joins the parts into exactly the lines and
# summary of the unsharded sweep (`imstwin sweep merge`).
#
# Usage (on a login node; prints the array's and the merge's job ids):
#   scripts/slurm/sweep-array.sh [--shards N] [--imstwin PATH] [--sbatch ARG]...
#       SCENARIO RUNS OUTDIR [-- MORE ARGS FOR imstwin sweep]
#
#   --shards N      array size (default 4); each shard runs ceil(RUNS/N) runs
#   --imstwin PATH  the binary (default: `imstwin` on PATH); give an absolute
#                   path on a shared file system
#   --sbatch ARG    passed to both sbatch calls (repeatable), e.g.
#                   --sbatch --partition=short --sbatch --time=01:00:00
#
# Results: OUTDIR/part-K.jsonl (+ .summary.json) per shard, then
# OUTDIR/sweep.jsonl and OUTDIR/sweep.summary.json. OUTDIR must be on a file
# system every node sees. A failed or interrupted shard leaves the merge
# job pending forever (afterok never holds): `scancel` it, rerun the shard
# by hand with the same --shard K/N, and run the merge command yourself.
#
# Each array task uses --cpus-per-task cores (default 1) for its runs
# (`--jobs $SLURM_CPUS_PER_TASK`).
set -euo pipefail

role="${IMSTWIN_SLURM_ROLE:-submit}"

case "$role" in
shard)
    # Inside array task K of N.
    : "${SLURM_ARRAY_TASK_ID:?not inside a Slurm array task}"
    : "${SLURM_ARRAY_TASK_COUNT:?not inside a Slurm array task}"
    k="$SLURM_ARRAY_TASK_ID"
    n="$SLURM_ARRAY_TASK_COUNT"
    jobs="${SLURM_CPUS_PER_TASK:-1}"
    exec "$IMSTWIN_BIN" sweep "$IMSTWIN_SCENARIO" --runs "$IMSTWIN_RUNS" \
        --shard "$k/$n" --jobs "$jobs" \
        --out "$IMSTWIN_OUTDIR/part-$k.jsonl" "$@"
    ;;
merge)
    parts=()
    for k in $(seq 1 "$IMSTWIN_SHARDS"); do
        parts+=("$IMSTWIN_OUTDIR/part-$k.jsonl")
    done
    exec "$IMSTWIN_BIN" sweep merge "${parts[@]}" --out "$IMSTWIN_OUTDIR/sweep.jsonl"
    ;;
submit) ;;
*)
    echo "sweep-array.sh: unknown IMSTWIN_SLURM_ROLE=$role" >&2
    exit 2
    ;;
esac

shards=4
bin=imstwin
sbatch_args=()
while [ $# -gt 0 ]; do
    case "$1" in
    --shards) shards="$2"; shift 2 ;;
    --imstwin) bin="$2"; shift 2 ;;
    --sbatch) sbatch_args+=("$2"); shift 2 ;;
    -h|--help) sed -n '2,30p' "$0"; exit 0 ;;
    --) break ;;
    -*) echo "sweep-array.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    *) break ;;
    esac
done
if [ $# -lt 3 ]; then
    echo "usage: sweep-array.sh [--shards N] [--imstwin PATH] [--sbatch ARG]... SCENARIO RUNS OUTDIR [-- ARGS]" >&2
    exit 2
fi
scenario="$1"; runs="$2"; outdir="$3"; shift 3
[ "${1:-}" = "--" ] && shift
case "$shards" in ''|*[!0-9]*|0) echo "sweep-array.sh: --shards $shards: a whole number >= 1" >&2; exit 2 ;; esac
case "$runs" in ''|*[!0-9]*|0) echo "sweep-array.sh: RUNS $runs: a whole number >= 1" >&2; exit 2 ;; esac
if [ "$shards" -gt "$runs" ]; then
    echo "sweep-array.sh: --shards $shards is more than RUNS $runs (empty shards)" >&2
    exit 2
fi
command -v "$bin" >/dev/null || { echo "sweep-array.sh: imstwin binary '$bin' not found" >&2; exit 2; }
bin="$(command -v "$bin")"
mkdir -p "$outdir"
outdir="$(cd "$outdir" && pwd)"
scenario="$(cd "$(dirname "$scenario")" && pwd)/$(basename "$scenario")"
self="$(cd "$(dirname "$0")" && pwd)/$(basename "$0")"

export IMSTWIN_BIN="$bin" IMSTWIN_SCENARIO="$scenario" IMSTWIN_RUNS="$runs" \
    IMSTWIN_OUTDIR="$outdir" IMSTWIN_SHARDS="$shards"

array_id="$(IMSTWIN_SLURM_ROLE=shard sbatch --parsable "${sbatch_args[@]}" \
    --job-name=imstwin-sweep --array="1-$shards" \
    --output="$outdir/part-%a.log" --export=ALL "$self" "$@")"
array_id="${array_id%%;*}"
merge_id="$(IMSTWIN_SLURM_ROLE=merge sbatch --parsable "${sbatch_args[@]}" \
    --job-name=imstwin-sweep-merge --dependency="afterok:$array_id" \
    --output="$outdir/merge.log" --export=ALL "$self")"
merge_id="${merge_id%%;*}"
echo "array $array_id ($shards shards), merge $merge_id -> $outdir/sweep.jsonl"
