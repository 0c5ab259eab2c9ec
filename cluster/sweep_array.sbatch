#!/usr/bin/env bash
# A parameter study as a job array, one scene per task on one rank, then its summary:
#   n=$(.venv/bin/python -m studies.sweep studies/specs/fiber_wall.toml --count)
#   jid=$(sbatch --parsable --array=0-$((n - 1)) cluster/sweep_array.sbatch studies/specs/fiber_wall.toml)
#   sbatch --dependency=afterany:$jid cluster/sweep_array.sbatch studies/specs/fiber_wall.toml summary
# Each task runs `python -m studies.sweep SPEC --task $SLURM_ARRAY_TASK_ID`, into
# results/<study name>/runs/ (or $OUT/runs/).  The summary job runs the sweep again: every finished run is
# found (by its scene text) and not run again, a missing one is run, and sweep.json is written.
# For the fiber-wall design study, make the summary job `python -m studies.design` (same folder).
# Cut off?  Resubmit the same array: finished runs return at once.
#SBATCH --job-name=spa-fem-sweep
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --mem-per-cpu=4G
#SBATCH --time=02:00:00
#SBATCH --output=slurm-%x-%A_%a.out
set -euo pipefail
spec=${1:?usage: sbatch --array=0-N cluster/sweep_array.sbatch SPEC.toml [summary]}
cd "${SLURM_SUBMIT_DIR:-.}"
export OMP_NUM_THREADS=1
out=()
if [[ -n "${OUT:-}" ]]; then out=(--out "$OUT"); fi
if [[ "${2:-}" == "summary" ]]; then
    exec .venv/bin/python -m studies.sweep "$spec" --workers 1 "${out[@]}"
fi
exec .venv/bin/python -m studies.sweep "$spec" --task "${SLURM_ARRAY_TASK_ID:?submit with --array}" "${out[@]}"
