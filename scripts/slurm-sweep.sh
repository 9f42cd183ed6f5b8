#!/usr/bin/env bash
# Submits a sweep to Slurm: a job array of N shards (`volley sweep MANIFEST
# --out DIR`, each element taking shard SLURM_ARRAY_TASK_ID of N), and a
# merge job (`volley sweep --merge DIR`) that runs once every element has
# succeeded (--dependency=afterok), and is cancelled if one fails.
#
# Usage: scripts/slurm-sweep.sh MANIFEST DIR N [--array=EXPR] [SBATCH_OPTION...]
#
#   --array=EXPR      submit only these shards (default 0-(N-1)), e.g. the
#                     shards `volley sweep --merge DIR` reports missing:
#                     finished tasks are skipped, so a shard is simply rerun.
#   SBATCH_OPTION     passed to both sbatch calls (e.g. --partition=debug,
#                     --cpus-per-task=8: each shard runs that many tasks at a time).
#
# DIR must be on a file system every node sees. The volley binary is
# $VOLLEY, else `volley` on PATH. Prints the two job ids.
set -euo pipefail
if [ $# -lt 3 ]; then
    echo "usage: $0 MANIFEST DIR N [--array=EXPR] [SBATCH_OPTION...]" >&2
    exit 2
fi
manifest=$1 dir=$2 shards=$3
shift 3
if ! [[ $shards =~ ^[1-9][0-9]*$ ]]; then
    echo "$0: N = $shards: expected an integer >= 1" >&2
    exit 2
fi
array="0-$((shards - 1))"
extra=()
for arg in "$@"; do
    case $arg in
        --array=*) array=${arg#--array=} ;;
        *) extra+=("$arg") ;;
    esac
done
volley=${VOLLEY:-$(command -v volley || true)}
if [ -z "$volley" ] || [ ! -x "$volley" ]; then
    echo "$0: no volley binary: set VOLLEY or put volley on PATH" >&2
    exit 2
fi
volley=$(realpath "$volley")
manifest=$(realpath "$manifest")
mkdir -p "$dir/slurm"
dir=$(realpath "$dir")
# The manifest is checked here, before anything is queued (exit 2 on a bad one).
"$volley" sweep "$manifest" --list >/dev/null

q() { printf '%q' "$1"; }
array_job=$(sbatch --parsable "${extra[@]}" \
    --job-name="sweep-$(basename "$manifest" .toml)" \
    --array="$array" \
    --output="$dir/slurm/shard-%A_%a.out" \
    --wrap="$(q "$volley") sweep $(q "$manifest") --out $(q "$dir") --shard-count $shards")
array_job=${array_job%%;*}
merge_job=$(sbatch --parsable "${extra[@]}" \
    --job-name="merge-$(basename "$manifest" .toml)" \
    --dependency="afterok:$array_job" --kill-on-invalid-dep=yes \
    --output="$dir/slurm/merge-%j.out" \
    --wrap="$(q "$volley") sweep --merge $(q "$dir")")
merge_job=${merge_job%%;*}
echo "array job $array_job (shards $array of $shards), merge job $merge_job"
