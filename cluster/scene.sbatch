#!/usr/bin/env bash
# One scene on N MPI ranks (one node or several):
#   sbatch --nodes=1 --ntasks=8 cluster/scene.sbatch cases/cuff/cuffA_sylgard184.toml accurate
# The result folder is results/<scene name>-<fidelity> under the checkout (or set OUT).
# A cut-off run keeps its converged steps (<folder>.incomplete); resubmit to run it again.  With
# CHECKPOINT=1 the run keeps <folder>.checkpoint after every converged step, and a resubmission
# resumes from the last one instead of from the start (load stepping, displacement formulation).
# --signal: SIGTERM 5 min before the time limit, so the step under way can finish.
#SBATCH --job-name=spa-fem-scene
#SBATCH --nodes=1
#SBATCH --ntasks=4
#SBATCH --cpus-per-task=1
#SBATCH --mem-per-cpu=4G
#SBATCH --time=04:00:00
#SBATCH --output=slurm-%x-%j.out
#SBATCH --signal=TERM@300
set -euo pipefail
scene=${1:?usage: sbatch cluster/scene.sbatch SCENE.toml [FIDELITY]}
fidelity=${2:-fast}
cd "${SLURM_SUBMIT_DIR:-.}"
export OMP_NUM_THREADS=1  # one thread per rank: MUMPS' BLAS must not oversubscribe the cores
# [solver] linear = "auto" chooses by the memory of the job's nodes; /proc/meminfo shows the whole
# node, so hand it the job's share (Slurm's MB are MiB; the first node's CPUs stand for every node's)
if [[ -n "${SLURM_MEM_PER_NODE:-}" ]]; then
  export SPA_NODE_MEMORY_MIB=$SLURM_MEM_PER_NODE
elif [[ -n "${SLURM_MEM_PER_CPU:-}" && -n "${SLURM_CPUS_ON_NODE:-}" ]]; then
  export SPA_NODE_MEMORY_MIB=$((SLURM_MEM_PER_CPU * SLURM_CPUS_ON_NODE))
fi
args=(run "$scene" --fidelity "$fidelity" --no-render)
if [[ -n "${OUT:-}" ]]; then args+=(--out "$OUT"); fi
if [[ "${CHECKPOINT:-0}" == 1 ]]; then args+=(--checkpoint); fi
srun .venv/bin/python -m fem "${args[@]}"
