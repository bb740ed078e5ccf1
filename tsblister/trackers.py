"""Post-step trackers: the save schedule, diagnostics, snapshots and progress lines.

A tracker is called after every accepted step with the TS. `SaveTracker` records a row at
each save time that the step reached or crossed; a crossed time is filled by the
stepper's own interpolation (TSInterpolate), so saving does not change the step sequence.
It only reads the solution: opening it writably would restart the stepper.
"""

import sys
import time

import numpy as np

from .grid import H


def save_times(params):
    """The save times: log- or evenly spaced up to t_end (t = 0 is recorded as well)."""
    t_end, n = params["t_end"], params["nsave"]
    if params["save"] == "linear":
        return np.linspace(t_end / n, t_end, n)
    first = min(params["t_save_first"], t_end)
    return np.geomspace(first, t_end, n) if n > 1 else np.array([t_end])


class SaveTracker:
    def __init__(self, grid, diagnostics, output, params, comm_rank):
        self.grid = grid
        self.diagnostics = diagnostics
        self.output = output
        self.times = save_times(params)
        self.snapshot_every = params["snapshot_every"]
        self.quiet = params["quiet"] or comm_rank != 0
        self.next = 0
        self.rows = 0
        self.work = grid.da.createGlobalVec()
        self.started = time.perf_counter()

    def record(self, t, U, ts=None):
        values = self.diagnostics(U)
        self.output.diagnostics(t, values)
        if self.snapshot_every and self.rows % self.snapshot_every == 0:
            full = self.grid.natural_gather(U)
            self.output.snapshot(t, None if full is None else full[..., H])
        self.rows += 1
        if not self.quiet:
            line = f"t={t:.4e} mass={values['mass']:.10g} H={values['H']:.5g} R={values['R']:.5g}"
            if ts is not None:
                line += (f" dt={ts.getTimeStep():.3e} steps={ts.getStepNumber()}"
                         f" newton={ts.getSNESIterations()}")
            line += f" wall={time.perf_counter() - self.started:.2f}s"
            print(line, file=sys.stdout, flush=True)
        return values

    def __call__(self, ts):
        t = ts.getTime()
        U = ts.getSolution()
        while self.next < len(self.times) and self.times[self.next] <= t * (1 + 1e-12):
            ts_k = self.times[self.next]
            if abs(ts_k - t) <= 1e-12 * t:
                self.record(t, U, ts)
            else:
                ts.interpolate(ts_k, self.work)
                self.record(ts_k, self.work, ts)
            self.next += 1

    @property
    def done(self):
        return self.next >= len(self.times)
