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
# 1D fits end at t = 1e-3: for N >= 7.5 the mean blister reaches the edge of [-1, 1] at
# t ~ 1.3e-3 (docs/reproduction.md).
"$PYTHON" -m tsblister.plot "$OUT" --out "$FIGURES" --table "$OUT/table.md" --fit-1d 1e-4 1e-3
echo "reproduce: $((SECONDS - started)) s in all (runs: $OUT/times.txt)"
