"""Ensembles: realizations first..first+M-1, each its own random stream, one after another."""

import sys
import time


def run_ensemble(sim, output, quiet):
    """Run the realizations of `sim`; write each to `output` as it completes."""
    p = sim.params
    m, first = p["realizations"], p["realization_first"]
    rank0 = sim.grid.da.comm.getRank() == 0
    if m == 1:
        sim.run(first, stream=output)
        return
    runs = []
    started = time.perf_counter()
    for k in range(m):
        r = first + k
        tracker = sim.run(r, progress=False)
        runs.append({"realization": r, "rows": tracker.arrays(), "snapshots": tracker.snapshots})
        output.ensemble(runs)
        if rank0 and not quiet:
            wall = time.perf_counter() - started
            left = wall / (k + 1) * (m - k - 1)
            rows = tracker.rows
            print(f"realization {r} done ({k + 1}/{m}): R(t_end)={rows['R'][-1]:.5g} "
                  f"H(t_end)={rows['H'][-1]:.5g} limited={rows['limited_faces'][-1]} "
                  f"wall={wall:.1f}s left~{left:.0f}s", file=sys.stdout, flush=True)
