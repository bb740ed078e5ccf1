"""One simulation: options -> problem -> TS -> hooks; runs one realization at a time."""

import math

from mpi4py import MPI

from .diagnostics import Diagnostics
from .grid import Grid
from .model import Blister
from .noise import PositivityError, make_noise, next_step
from .stepping import make_ts
from .trackers import SaveTracker


class RunStopped(Exception):
    """The run could not go on; the message says where and why."""


class Simulation:
    def __init__(self, comm, params):
        self.params = params
        self.grid = Grid(comm, params["dim"], params["L"], params["bc"],
                         default_nodes=201 if params["dim"] == 1 else 81)
        self.problem = Blister(self.grid, params)
        self.ts = make_ts(self.problem, params)
        self.diagnostics = Diagnostics(self.grid, params["eps"])
        self.noise, self.pre_step, self.post_noise = (None, None, None)
        if params["N"] > 0:
            self.noise, self.pre_step, self.post_noise = make_noise(self.problem, params)
        self._counts0 = (0, 0)

    def counters(self):
        """Cumulative interventions of the current realization, summed over ranks."""
        ts = self.ts
        limited = 0
        if self.noise is not None:
            limited = self.grid.da.comm.tompi4py().allreduce(self.noise.limited_faces, op=MPI.SUM)
        return {"limited_faces": limited,
                "snes_failures": ts.getSNESFailures() - self._counts0[0],
                "step_rejections": ts.getStepRejections() - self._counts0[1]}

    def run(self, realization=0, stream=None, label="", progress=True):
        """Integrate realization `realization` from t = 0 to t_end; returns its tracker."""
        p, ts = self.params, self.ts
        U = self.problem.initial_state()
        if self.noise is not None:
            self.noise.realization = realization
            self.noise.limited_faces = 0
            self.noise.frozen_interval = None
        self.problem.noise_source = None
        ts.setTime(0.0)
        ts.setStepNumber(0)
        ts.setTimeStep(p["dt"])
        ts.setMaxTime(end_time(p))
        self._counts0 = (ts.getSNESFailures(), ts.getStepRejections())
        tracker = SaveTracker(self.grid, self.diagnostics, p, self.counters, stream, label,
                              progress)
        tracker.record(0.0, U)

        def post_step(ts):
            if self.post_noise is not None:
                self.post_noise(ts)
            if p["N"] > 0:  # on to the next interval boundary after a subdivided one
                ts.setTimeStep(next_step(ts.getTime(), p["dt"]))
            tracker(ts)

        ts.setPreStep(self.pre_step)
        ts.setPostStep(post_step)
        try:
            ts.solve(U)
        except PositivityError as err:
            raise RunStopped(f"realization {realization}: {err}") from None
        reason = ts.getConvergedReason()
        if reason < 0 or not tracker.done:
            raise RunStopped(f"realization {realization} stopped at t={ts.getTime():.6e} after "
                             f"{ts.getStepNumber()} steps: {_reason_name(reason)}")
        return tracker


def end_time(params):
    """t_end, rounded up to whole noise intervals when N > 0."""
    if params["N"] > 0:
        return math.ceil(params["t_end"] / params["dt"] - 1e-9) * params["dt"]
    return params["t_end"]


def _reason_name(reason):
    from petsc4py import PETSc

    names = {v: k for k, v in vars(PETSc.TS.ConvergedReason).items() if isinstance(v, int)}
    return names.get(reason, str(reason))
