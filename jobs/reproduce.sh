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
# 1D fits over [1e-4, 1e-3] (table.md) and [1e-3, 1e-2] (table_late.md): the noisy runs'
# box, [-3, 3], holds the N = 8 blister to 1e-2 (docs/reproduction.md).
"$PYTHON" -m tsblister.plot "$OUT" --out "$FIGURES" --table "$OUT/table.md" --fit-1d 1e-4 1e-3
"$PYTHON" -m tsblister.plot "$OUT" --out "$FIGURES" --table "$OUT/table_late.md" \
  --fit-1d 1e-3 1e-2 --only fig5 > /dev/null
echo "reproduce: $((SECONDS - started)) s in all (runs: $OUT/times.txt)"
