#!/bin/bash
# Figure 2: the 2D blister on [-1, 1]^2 with 41 x 41 nodes (dx = 0.05), N = 0 to t = 1e-2
# (the front reaches the edge later) and N = 1 with 20 realizations to t = 1e-3, by the 2D
# default noise scheme, the midpoint scheme in blocks of 4 x 4 nodes (exactly Gibbs-
# invariant; docs/noise.md: its comparison with Euler-Maruyama on the same paths), at
# dt = 2e-7 on the Brownian path of 1.6e-6, snapshots through t = 1.4e-4.
#   jobs/fig2.sh [--quick]         writes out/campaign/fig2_N0.h5, fig2_N1.h5
# --quick: 21 x 21 nodes, 2 realizations, to t = 2e-4.
source "$(dirname "$0")/campaign.sh"
NODES=41; M=20; T_NOISY=1e-3; DT=2e-7
if [ "$QUICK" = 1 ]; then NODES=21; M=2; T_NOISY=2e-4; DT=1.6e-6; fi
common=(-options_file options/n0_2d.opts -da_grid_x "$NODES" -da_grid_y "$NODES"
        -blister_nsave 41 -blister_t_save_first 1e-5)
started=$SECONDS
run fig2_N0 "${common[@]}" -blister_t_end 1e-2 -blister_ensemble_groups 1
# The batched scheme shares the members over the ranks itself and does not read the file's
# TS options (-options_left 0: no warning that they were unused).
run fig2_N1 "${common[@]}" -blister_N 1 -blister_realizations "$M" -blister_t_end "$T_NOISY" \
  -blister_dt "$DT" -blister_noise_dt 1.6e-6 -blister_ensemble_groups 1 -options_left 0
echo "fig2: $((SECONDS - started)) s in all"
