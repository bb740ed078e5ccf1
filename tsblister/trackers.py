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

from .diagnostics import NAMES as DIAGNOSTICS
from .grid import H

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


class WallWatch:
    """Says once, in one line, when the blister region of a realization first comes within
    -blister_wall_gap of the boundary; with -blister_wall_action fail it raises `error`
    instead. Called with the same numbers on every rank, so every rank acts alike."""

    def __init__(self, params, error, comm=None):
        self.gap, self.error = watched_gap(params), error
        self.fail = params["wall_action"] == "fail"
        self.quiet = comm is not None and comm.rank != 0  # a warning, not a progress line
        self.said = False

    def __call__(self, t, realizations, gaps):
        gaps = np.asarray(gaps, dtype=float)
        close = np.flatnonzero(gaps < self.gap)
        if self.said or not self.gap or not close.size:
            return
        k = close[np.argmin(gaps[close])]
        text = wall_message(t, realizations[k], gaps[k], self.gap)
        if self.fail:
            raise self.error(f"{text} (-blister_wall_action fail)")
        self.said = True
        if not self.quiet:
            print(f"tsblister: warning: {text}", file=sys.stderr, flush=True)


def watched_gap(params):
    """-blister_wall_gap, or 0 (not watched) for a flat film, which has no blister."""
    return 0.0 if params["ic"] == "flat" else params["wall_gap"]


def wall_message(t, realization, gap, limit):
    return (f"the blister region of realization {int(realization)} came within {gap:.4g} of "
            f"the boundary at t={t:.4e} (-blister_wall_gap {limit:g}): the box is too small "
            f"to measure the blister beyond this time")


class SaveTracker:
    """Rows of diagnostics and interventions at the save times, kept and (optionally) written.

    The diagnostics are computed on rank 0 from the gathered heights, as one member of a
    batch (diagnostics.py), and shared with every rank. `stream` is an Output to append each
    row to as it comes (single runs), or None; `watch(t, gap)` sees each row's wall gap.
    """

    def __init__(self, grid, diagnostics, params, counters, stream=None, progress=True,
                 watch=None):
        self.grid = grid
        self.diagnostics = diagnostics
        self.counters = counters  # () -> {intervention name: cumulative count}
        self.stream = stream
        self.watch = watch
        self.comm = grid.da.comm.tompi4py()
        self.times = save_times(params)
        self.snapshot_every = params["snapshot_every"]
        self.quiet = params["quiet"] or not progress or grid.da.comm.getRank() != 0
        self.work = grid.da.createGlobalVec()
        self.next = 0
        self.rows = {k: [] for k in ("t",) + DIAGNOSTICS + INTERVENTIONS}
        self.snapshots = {"t": [], "h": []}
        self.started = time.perf_counter()

    def record(self, t, U, ts=None):
        full = self.grid.natural_gather(U)
        h = None if full is None else full[..., H]
        values = None
        if h is not None:
            values = {k: v[0].copy() if np.ndim(v) > 1 else v[0]
                      for k, v in self.diagnostics(h[None]).items()}
        values = dict(self.comm.bcast(values, root=0), **self.counters())
        self.rows["t"].append(t)
        for key, value in values.items():
            self.rows[key].append(value)
        snap = self.snapshot_every and (len(self.rows["t"]) - 1) % self.snapshot_every == 0
        if snap:
            self.snapshots["t"].append(t)
            self.snapshots["h"].append(h)
        if self.stream is not None:
            self.stream.append_row(t, values, h if snap else None, snap)
        if not self.quiet:
            line = f"t={t:.4e} mass={values['mass']:.10g} H={values['H']:.5g} " \
                   f"R={values['R']:.5g} front={values['front']:.5g}"
            if ts is not None:
                line += (f" dt={ts.getTimeStep():.3e} steps={ts.getStepNumber()}"
                         f" newton={ts.getSNESIterations()}")
            if values["limited_faces"]:
                line += f" limited={values['limited_faces']}"
            line += f" wall={time.perf_counter() - self.started:.2f}s"
            print(line, file=sys.stdout, flush=True)
        if self.watch is not None:
            self.watch(t, values["wall_gap"])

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
