#!/bin/bash
#SBATCH --array=0-3
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%A_%a.out
# Every task runs the same command: the first creates the dataset, the others join it;
# each computes its shard (SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT).
flexmc run dispersions/greensite-maxq.toml --out "${OUT:-/scratch/greensite-maxq}" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" "$@"
