#!/bin/bash
# interaug augment on a Slurm job array: one shard per array task.
#
#   sbatch docs/augment/slurm-array.sh                     # the 8 shards
#   sbatch --array=3,5 docs/augment/slurm-array.sh         # only shards 3 and 5 again
#   jid=$(sbatch --parsable docs/augment/slurm-array.sh)
#   sbatch --dependency=afterok:$jid --wrap \
#       "target/release/interaug augment merge aug/shard-* --out aug/all"
#
# SHARDS must equal the number of tasks in the full array (0 to SHARDS-1):
# the shard index K is SLURM_ARRAY_TASK_ID itself (0-based), so number the
# array from 0. N is given here, not read from SLURM_ARRAY_TASK_COUNT, so that
# a resubmission of a few tasks (--array=3,5) keeps the same split.
# A task that was cut off (time limit, preemption) resumes where it stopped
# when it runs again: finished motions are skipped.
#
#SBATCH --job-name=interaug-augment
#SBATCH --array=0-7
#SBATCH --cpus-per-task=8
#SBATCH --mem=4G
#SBATCH --time=01:00:00
#SBATCH --output=augment-%A_%a.log
set -euo pipefail

SHARDS=${SHARDS:-8}                                # = the array's size
BIN=${BIN:-target/release/interaug}                # cargo build --release -p interaug-exporter
BLOB=${BLOB:-target/small.postcard}                # interaug export fixtures/cmu25-small -o ...
SPEC=${SPEC:-docs/augment/spec.toml}
CONFIG=${CONFIG:-fixtures/cmu25-small/config.json} # joint names (bones by name, CSV/C3D labels)
OUT_ROOT=${OUT_ROOT:-aug}
FORMATS=${FORMATS:-npy}

: "${SLURM_ARRAY_TASK_ID:?run this as a Slurm array task (sbatch), or set SLURM_ARRAY_TASK_ID}"

exec "$BIN" augment "$BLOB" --spec "$SPEC" --config "$CONFIG" --format "$FORMATS" \
    --shard-from-env "$SHARDS" --jobs "${SLURM_CPUS_PER_TASK:-1}" \
    --out "$OUT_ROOT/shard-$SLURM_ARRAY_TASK_ID"
