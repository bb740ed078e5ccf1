#!/bin/bash
# Slurm template for a tsblister campaign on a cluster. Copy it, set the #SBATCH lines and
# the three variables below, then: sbatch jobs/slurm.sbatch
#
# The run checkpoints every CHECKPOINT_SECONDS; when Slurm's time limit comes, Slurm sends
# SIGTERM (--signal asks for it 5 minutes early), tsblister writes a final checkpoint and
# exits with status 3, and the job requeues itself. A requeued job finds the checkpoint and
# continues from it, appending to the same output file. Only 3 (stopped by a signal) is
# requeued: 4 (the run cannot go on) and 2 (bad input) would fail again.
#SBATCH --job-name=tsblister
#SBATCH --nodes=1
#SBATCH --ntasks=2
#SBATCH --time=24:00:00
#SBATCH --signal=TERM@300
#SBATCH --requeue
#SBATCH --output=tsblister-%j.log

set -euo pipefail
OPTIONS=${OPTIONS:-options/n8.opts}      # the campaign's options file
OUTPUT=${OUTPUT:-out/n8.h5}              # its output file
CHECKPOINT=${CHECKPOINT:-$OUTPUT.ckpt}   # the checkpoint (rewritten atomically)
CHECKPOINT_SECONDS=${CHECKPOINT_SECONDS:-1800}
LAUNCH=${LAUNCH:-srun}                   # srun under Slurm; "mpiexec -n 2" to try it locally

cd "${SLURM_SUBMIT_DIR:-$(dirname "$0")/..}"
mkdir -p "$(dirname "$OUTPUT")"
RESTART=()
if [ -f "$CHECKPOINT" ] && [ -f "$OUTPUT" ]; then
  RESTART=(-blister_restart "$CHECKPOINT")
fi
status=0
$LAUNCH .venv/bin/python -m tsblister -options_file "$OPTIONS" -blister_output "$OUTPUT" \
  -blister_checkpoint "$CHECKPOINT" -blister_checkpoint_seconds "$CHECKPOINT_SECONDS" \
  "${RESTART[@]}" "$@" || status=$?
if [ "$status" -eq 3 ] && [ -n "${SLURM_JOB_ID:-}" ]; then
  scontrol requeue "$SLURM_JOB_ID"   # stopped by the time limit: continue in a new job
fi
exit "$status"
