#!/usr/bin/env bash
# A Slurm batch job that runs an MPI scaling sweep across nodes:
#   sbatch experiments/slurm-sweep.sh       (edit the #SBATCH lines for your cluster)
# Every rank is one Slurm task with a CPU set of --cpus-per-task cores of its own (mpirun
# inside the allocation binds each rank to PE=T cores); the rank's pinned team of T workers
# stays inside that set, and `--show-pinning` prints each rank's set and cores. The sweep
# runs 1, 2, 4, ... ranks up to the allocation's tasks, on a 1M-disc corner rush, and writes
# its CSV (ranks, threads per rank, MPI library), charts and Amdahl fit like every sweep.
#SBATCH --job-name=collide-mpi
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=4
#SBATCH --cpus-per-task=4
#SBATCH --time=02:00:00
#SBATCH --exclusive
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-$(dirname "$0")/..}"
module load openmpi 2>/dev/null || true     # where the cluster provides MPI as a module
cargo build --release --features mpi
T=${SLURM_CPUS_PER_TASK:-1}
TASKS=${SLURM_NTASKS:-1}
RANKS="1"
P=2
while [ "$P" -le "$TASKS" ]; do RANKS="$RANKS, $P"; P=$((P * 2)); done
OUT=notes/results/${SLURM_CLUSTER_NAME:-cluster}-job${SLURM_JOB_ID:-local}/mpi-scaling
mkdir -p "$OUT"
cat > "$OUT/study.toml" <<TOML
name = "mpi-scaling"
description = "strong scaling over nodes: ranks x $T threads, rush-1m-0.9"
inputs = ["preset:rush-1m-0.9"]
engines = ["mpi"]
ranks = [$RANKS]
threads = [$T]
pins = ["compact"]
mpirun_args = ["--map-by", "ppr:${SLURM_NTASKS_PER_NODE:-1}:node:PE=$T", "--bind-to", "core"]
reps = 3
warmup = 1
TOML
target/release/collide sweep "$OUT/study.toml" --out "$OUT" --plot --quiet
