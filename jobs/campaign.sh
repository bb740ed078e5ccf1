# Shared by the campaign scripts (sourced): output folder, launcher, timing and --quick.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT=${OUT:-out/campaign}
LAUNCH=${LAUNCH:-.venv/bin/mpiexec -n 2}  # "srun" under Slurm (see jobs/slurm.sbatch)
GROUPS_=${GROUPS_:-2}                    # ensemble groups: one per rank of LAUNCH
PYTHON=${PYTHON:-.venv/bin/python}
QUICK=0
for arg in "$@"; do
  case "$arg" in
    --quick) QUICK=1 ;;
    *) echo "$(basename "$0"): unknown argument '$arg' (only --quick)" >&2; exit 2 ;;
  esac
done
mkdir -p "$OUT"

# run NAME OPTIONS...: one tsblister run into $OUT/NAME.h5, with tsblister's progress line
# per realization (time left) and the run's wall time (the
# OPTIONS come after the default ensemble groups, so they may override them). A run whose
# blister region comes within 0.1 of the boundary fails (status 4): its box is too small.
run() {
  local name=$1; shift
  local start=$SECONDS
  echo "[$name] started $(date +%T)"
  $LAUNCH "$PYTHON" -m tsblister -blister_ensemble_groups "$GROUPS_" -blister_wall_action fail \
    "$@" -blister_output "$OUT/$name.h5"
  echo "[$name] done in $((SECONDS - start)) s"
  echo "$name $((SECONDS - start))" >> "$OUT/times.txt"
}
