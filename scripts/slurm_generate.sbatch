#!/bin/bash
# One shard per task of a SLURM job array: `--shard auto` reads the shard from the array
# (--array=0-15, 1-16 and stepped arrays all work), every shard shares one cache, and the
# shard folders are merged by hard links afterwards (docs/cluster.md):
#
#   RECIPE=recipe.toml OUT=/scratch/$USER/dsec-snow sbatch --array=0-15 scripts/slurm_generate.sbatch
#   snowkey merge $OUT/all $OUT/shard-*
#
# make test-cluster submits this file as it is.
#SBATCH --job-name=snowkey
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
: "${RECIPE:?set RECIPE to the recipe file}"
: "${OUT:?set OUT to the folder of the shard folders}"
SNOWKEY=${SNOWKEY:-snowkey}
"$SNOWKEY" generate "$RECIPE" \
    --out "$OUT/shard-$SLURM_ARRAY_TASK_ID" \
    --shard auto \
    --cache "${CACHE:-$OUT/cache}" \
    --jobs "${SLURM_CPUS_PER_TASK:-1}" \
    --resume
