#!/bin/sh
# One task of a Slurm job array: shard $SLURM_ARRAY_TASK_ID of $SLURM_ARRAY_TASK_COUNT.
#   sbatch --array=0-$((N - 1)) --export=ALL,TGM_INPUTS=/data/recordings,TGM_PARTS=/scratch/parts \
#     examples/batch/slurm-shard.sh
# Exit code 3 (some session lost data or was left out) still wrote the part: the task succeeds,
# and the merge reports the loss.
#SBATCH --job-name=tgm-shard
#SBATCH --cpus-per-task=2
set -u
tgm convert "$TGM_INPUTS" --input-root "$TGM_INPUTS" \
  --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT" --parts "$TGM_PARTS" \
  --jobs "${SLURM_CPUS_PER_TASK:-1}" --force || [ $? -eq 3 ]
