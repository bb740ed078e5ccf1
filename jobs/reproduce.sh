#!/bin/bash
# The whole reproduction: both campaigns, then the figures and the table of docs/reproduction.md.
#   jobs/reproduce.sh [--quick]    figures in $FIGURES (default docs/figures; --quick: $OUT/figures)
source "$(dirname "$0")/campaign.sh"
started=$SECONDS
rm -f "$OUT/times.txt"
bash jobs/fig2.sh "$@"
bash jobs/fig35.sh "$@"
FIGURES=${FIGURES:-docs/figures}
if [ "$QUICK" = 1 ]; then FIGURES=$OUT/figures; fi
# 1D fits over [1e-4, 1e-3], the window of the earlier campaigns, whose [-1, 1] the N >= 7.5
# blister filled by t ~ 1.3e-3; the noisy runs' box now holds it to 1e-2
# (`python -m tsblister.plot ... --fit-1d 1e-3 1e-2` fits the late window).
"$PYTHON" -m tsblister.plot "$OUT" --out "$FIGURES" --table "$OUT/table.md" --fit-1d 1e-4 1e-3
echo "reproduce: $((SECONDS - started)) s in all (runs: $OUT/times.txt)"
