"""Post-step trackers: the save schedule, diagnostics, snapshots and progress lines.

A tracker is called after every accepted step with the TS. `SaveTracker` records a row at
each save time that the step reached or crossed; a crossed time is filled by the
stepper's own interpolation (TSInterpolate), so saving does not change the step sequence.
With noise the save times are rounded up to whole steps of the fixed dt, so rows are the
state at a step's end, after its increment. Trackers only read the solution: opening it
writably would restart the stepper.
"""

import sys
import time

import numpy as np

from .grid import H

DIAGNOSTICS = ("mass", "H", "R", "X")
INTERVENTIONS = ("limited_faces", "snes_failures", "step_rejections", "rejections", "nonpositive")


def save_times(params):
    """The save times: log- or evenly spaced up to t_end (t = 0 is recorded as well); with
    noise, rounded up to whole intervals of dt, as t_end is."""
    t_end, n = params["t_end"], params["nsave"]
    if params["save"] == "linear":
        times = np.linspace(t_end / n, t_end, n)
    else:
        first = min(params["t_save_first"], t_end)
        times = np.geomspace(first, t_end, n) if n > 1 else np.array([t_end])
    if params["N"] > 0:
        dt = params["dt"]
        times = np.unique(np.ceil(times / dt - 1e-9) * dt)
    return times


class SaveTracker:
    """Rows of diagnostics and interventions at the save times, kept and (optionally) written.

    `stream` is an Output to append each row to as it comes (single runs), or None.
    """

    def __init__(self, grid, diagnostics, params, counters, stream=None, progress=True):
        self.grid = grid
        self.diagnostics = diagnostics
        self.counters = counters  # () -> {intervention name: cumulative count}
        self.stream = stream
        self.times = save_times(params)
        self.snapshot_every = params["snapshot_every"]
        self.quiet = params["quiet"] or not progress or grid.da.comm.getRank() != 0
        self.work = grid.da.createGlobalVec()
        self.next = 0
        self.rows = {k: [] for k in ("t",) + DIAGNOSTICS + INTERVENTIONS}
        self.snapshots = {"t": [], "h": []}
        self.started = time.perf_counter()

    def record(self, t, U, ts=None):
        values = dict(self.diagnostics(U), **self.counters())
        self.rows["t"].append(t)
        for key, value in values.items():
            self.rows[key].append(value)
        snap = self.snapshot_every and (len(self.rows["t"]) - 1) % self.snapshot_every == 0
        h = None
        if snap:
            full = self.grid.natural_gather(U)
            h = None if full is None else full[..., H]
            self.snapshots["t"].append(t)
            self.snapshots["h"].append(h)
        if self.stream is not None:
            self.stream.append_row(t, values, h if snap else None, snap)
        if not self.quiet:
            line = f"t={t:.4e} mass={values['mass']:.10g} H={values['H']:.5g} " \
                   f"R={values['R']:.5g}"
            if ts is not None:
                line += (f" dt={ts.getTimeStep():.3e} steps={ts.getStepNumber()}"
                         f" newton={ts.getSNESIterations()}")
            if values["limited_faces"]:
                line += f" limited={values['limited_faces']}"
            line += f" wall={time.perf_counter() - self.started:.2f}s"
            print(line, file=sys.stdout, flush=True)

    def __call__(self, ts):
        t = ts.getTime()
        U = ts.getSolution()
        while self.next < len(self.times) and self.times[self.next] <= t * (1 + 1e-12):
            t_save = self.times[self.next]
            if abs(t_save - t) <= 1e-12 * t:
                self.record(t, U, ts)
            else:
                ts.interpolate(t_save, self.work)
                self.record(t_save, self.work, ts)
            self.next += 1

    def restore(self, state):
        """Continue from a checkpointed tracker state (checkpoint.read)."""
        self.next = state["next"]
        self.rows = {k: list(v) for k, v in state["rows"].items()}
        self.snapshots = {k: list(v) for k, v in state["snapshots"].items()}

    @property
    def done(self):
        return self.next >= len(self.times)

    def arrays(self):
        """The rows as numpy arrays."""
        return {k: np.array(v) for k, v in self.rows.items()}
