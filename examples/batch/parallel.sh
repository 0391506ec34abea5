#!/bin/sh
# Every shard on one big machine with GNU parallel, TGM_SHARDS at a time (default: one per core),
# each converting one session at a time; then the merge.
#   TGM_INPUTS=/data/recordings TGM_PARTS=/scratch/parts TGM_DATASET=/data/dataset \
#     sh examples/batch/parallel.sh
# Exit code 3 (data lost or sessions left out) still wrote the part; the merge reports it.
set -eu
export TGM_INPUTS TGM_PARTS
shards=${TGM_SHARDS:-$(nproc)}
seq 0 $((shards - 1)) | parallel --halt now,fail=1 -j "$shards" \
  'tgm convert "$TGM_INPUTS" --input-root "$TGM_INPUTS" --shard {}/'"$shards"' \
     --parts "$TGM_PARTS" --jobs 1 --force || [ $? -eq 3 ]'
tgm merge "$TGM_PARTS" --shards "$shards" --out "$TGM_DATASET" --force
