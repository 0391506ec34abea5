#!/bin/sh
# The merge, once every task of the array has succeeded:
#   sbatch --dependency=afterok:$ARRAY_JOB_ID \
#     --export=ALL,TGM_PARTS=/scratch/parts,TGM_SHARDS=$N,TGM_DATASET=/data/dataset \
#     examples/batch/slurm-merge.sh
#SBATCH --job-name=tgm-merge
#SBATCH --cpus-per-task=2
set -u
tgm merge "$TGM_PARTS" --shards "$TGM_SHARDS" --out "$TGM_DATASET" \
  --jobs "${SLURM_CPUS_PER_TASK:-1}" --force
