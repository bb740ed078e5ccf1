#!/bin/bash
# Figures 3 to 5: the 1D blister for N in {0, 2.5, 5.3, 7.5, 8}, 40 realizations each,
# midpoint scheme, snapshots and R(t) from 1e-5 to 1e-2 (profiles at 7.8e-3). N = 0 on
# [-1, 1]; the noisy runs on [-3, 3], which holds the N = 8 blister region 0.65 (at
# dx = 0.05: 0.40) from the walls up to t = 1e-2 (docs/reproduction.md). Every run stops
# if the region comes within 0.1 of the wall (campaign.sh). The grid, each at the dt that
# the dx study found converged (halving it moves <R> and <front> of N = 8 by less than 1%
# at 1e-4, 1e-3 and 1e-2):
#   DX=0.025 (default): 81 and 241 nodes, dt = 6.25e-8, 53 min; as dx = 0.0125 up to 1e-3
#            (at 1e-2 within 2 SE, 80 realizations: about 6%)
#   DX=0.05: 41 and 121 nodes, dt = 1.25e-7, 15 min; at N = 8 R and the front 5% short of
#            dx = 0.025 at 1e-3
#   jobs/fig35.sh [--quick]        writes out/campaign/fig35_N*.h5 (OUT=... to change)
# --quick: 4 realizations, dx = 0.1 (21 nodes on [-1, 1], 41 on [-2, 2]), to t = 1e-3 (a
# test of the campaign, not of the paper).
source "$(dirname "$0")/campaign.sh"
M=40; L_NOISY=3; T_END=1e-2
case "${DX:=0.025}" in
  0.05) NODES=41; NODES_NOISY=121; DT=1.25e-7 ;;
  0.025) NODES=81; NODES_NOISY=241; DT=6.25e-8 ;;
  *) echo "fig35.sh: DX=$DX has no measured dt (DX=0.025 or 0.05)" >&2; exit 2 ;;
esac
if [ "$QUICK" = 1 ]; then M=4; NODES=21; L_NOISY=2; NODES_NOISY=41; T_END=1e-3; DT=1e-6; fi
common=(-options_file options/n8.opts -blister_t_end "$T_END"
        -blister_nsave 41 -blister_t_save_first 1e-5)
started=$SECONDS
run fig35_N0 "${common[@]}" -da_grid_x "$NODES" -blister_N 0 -blister_realizations 1 \
  -ts_type bdf -ts_bdf_order 2 -ts_adapt_type basic -blister_dt 1e-9 -blister_ensemble_groups 1
for N in 2.5 5.3 7.5 8; do
  run "fig35_N$N" "${common[@]}" -blister_L "$L_NOISY" -da_grid_x "$NODES_NOISY" \
    -blister_N "$N" -blister_realizations "$M" -blister_dt "$DT" \
    -blister_ensemble_groups 1  # the batches share the members over the ranks
done
echo "fig35: $((SECONDS - started)) s in all"
