#!/usr/bin/env bash
# A resolution sweep spread over a Slurm job array, then merged.
#
#   sbatch docs/cluster/sweep-array.sh            # the 8 shards
#   sbatch --dependency=afterok:JOBID --wrap \
#     "eoshape merge out/parts/* --out out/sweep --max-error 1e-2"
#
# Each task runs its own deterministic slice (eoshape reads SLURM_ARRAY_TASK_ID,
# SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT) and writes out/parts/<id>/sweep-part.json;
# `eoshape merge` refuses parts of different sweeps and any missing or repeated shard.
#SBATCH --job-name=eoshape-sweep
#SBATCH --array=0-7
#SBATCH --cpus-per-task=4
#SBATCH --mem=8G
#SBATCH --time=01:00:00
set -euo pipefail
eoshape sweep targets/step-channel.png \
  --resolutions 4..256:4 --lambda 0,1e-3,1e-2 \
  --out "out/parts/${SLURM_ARRAY_TASK_ID}"
