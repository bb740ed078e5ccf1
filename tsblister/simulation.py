"""One simulation: options -> problem -> TS -> hooks; runs one realization at a time."""

import math
import signal

from mpi4py import MPI

from .checkpoint import scatter_state
from .diagnostics import Diagnostics
from .grid import Grid
from .model import Blister
from .noise import PositivityError, dyadic_step, make_noise, next_step
from .steppers.ts import make_ts
from .trackers import SaveTracker, WallWatch


class RunStopped(Exception):
    """The run could not go on; the message says where and why."""


class Interrupted(Exception):
    """A signal or -blister_stop_at ended the run after a checkpoint (if one was asked for)."""

    def __init__(self, message, signalled):
        super().__init__(message)
        self.signalled = signalled


_SIGNAL = {"number": 0}


def catch_signals():
    """SIGTERM and SIGINT (a wall-time limit, Ctrl-C) end the run at the next step end."""
    def handler(number, frame):
        _SIGNAL["number"] = number
    for number in (signal.SIGTERM, signal.SIGINT):
        signal.signal(number, handler)


class Simulation:
    def __init__(self, comm, params):
        self.params = params
        self.grid = Grid(comm, params["dim"], params["L"], params["bc"],
                         default_nodes=201 if params["dim"] == 1 else 81)
        self.problem = Blister(self.grid, params)
        self.ts, self.solver_defaults = make_ts(self.problem, params)
        self.diagnostics = Diagnostics.of(self.grid, params)
        self.noise, self.pre_step, self.post_noise = (None, None, None)
        if params["N"] > 0:
            self.noise, self.pre_step, self.post_noise = make_noise(self.problem, params)
        self.step_after = dyadic_step if params["noise_scheme"] == "ts_midpoint" else next_step
        self.realization = 0
        self._counts0 = (0, 0)
        self._mpi = self.grid.da.comm.tompi4py()
        self.watch = WallWatch(params, RunStopped, self._mpi)  # once per run, not per member

    def counters(self):
        """Cumulative interventions of the current realization, summed over ranks."""
        ts = self.ts
        limited = 0
        if self.noise is not None:
            limited = self._mpi.allreduce(self.noise.limited_faces, op=MPI.SUM)
        return {"limited_faces": limited,
                "snes_failures": ts.getSNESFailures() - self._counts0[0],
                "step_rejections": ts.getStepRejections() - self._counts0[1],
                "rejections": 0, "nonpositive": 0}

    def run(self, realization=0, stream=None, progress=True, resume=None, checkpoint=None):
        """Integrate one realization to t_end; returns its tracker.

        resume: a checkpoint state (checkpoint.read) to continue from; checkpoint: a callable
        (ts, tracker, force) that writes one when it is due (or when forced).
        """
        p, ts = self.params, self.ts
        self.realization = realization
        U = self.problem.initial_state()
        self.problem.noise_source = None
        tracker = SaveTracker(self.grid, self.diagnostics, p, self.counters, stream,
                              progress=progress,
                              watch=lambda t, gap: self.watch(t, [realization], [gap]))
        counted = (0, 0)
        if resume is None:
            t0, step0, dt0 = 0.0, 0, p["dt"]
        else:
            scatter_state(self, resume["U"], U)
            t0, step0, dt0 = resume["t"], resume["step"], resume["dt"]
            tracker.restore(resume["tracker"])
            counted = tuple(resume["counters"][k] for k in ("snes_failures", "step_rejections"))
        if self.noise is not None:
            self.noise.realization = realization
            self.noise.frozen_interval = None
            self.noise.limited_faces = 0
            if resume is not None:  # each rank holds a share; rank 0 carries the total
                self.noise.limited_faces = resume["counters"]["limited_faces"] \
                    if self._mpi.rank == 0 else 0
        ts.setTime(t0)
        ts.setStepNumber(step0)
        ts.setTimeStep(dt0)
        ts.setMaxTime(end_time(p))
        self._counts0 = (ts.getSNESFailures() - counted[0], ts.getStepRejections() - counted[1])
        if resume is None:
            tracker.record(0.0, U)
        stop_at = p["stop_at"]

        def post_step(ts):
            self.solver_defaults.clear()  # read by now, by this TS alone
            if self.post_noise is not None:
                self.post_noise(ts)
            t = ts.getTime()
            if p["N"] > 0:  # on to the next interval boundary (ts_midpoint: the next node
                ts.setTimeStep(self.step_after(t, p["dt"]))  # of the Brownian tree)
            tracker(ts)
            boundary = p["N"] == 0 or abs(t / p["dt"] - round(t / p["dt"])) < 1e-6
            if not boundary:
                return
            signalled = self._mpi.allreduce(_SIGNAL["number"], op=MPI.MAX)
            stop = signalled or (stop_at > 0 and t >= stop_at * (1 - 1e-12))
            # Deterministic runs stop at the next regular checkpoint after stop_at, where the
            # uninterrupted run restarts its history too; noisy runs have none to restart.
            force = bool(signalled) or (stop and p["N"] > 0)
            wrote = checkpoint(ts, tracker, force=force) if checkpoint is not None else False
            every = p["checkpoint_steps"]
            if p["N"] == 0 and (wrote or (every and ts.getStepNumber() % every == 0)):
                ts.restartStep()  # on the schedule of checkpoints, written or not
            if stop and not signalled and p["N"] == 0 and p["checkpoint"] and not wrote:
                stop = False
            if stop:
                why = f"signal {signalled}" if signalled else f"-blister_stop_at {stop_at:g}"
                raise Interrupted(f"realization {realization} stopped at t={t:.6e} "
                                  f"after {ts.getStepNumber()} steps ({why})", bool(signalled))

        ts.setPreStep(self.pre_step)
        ts.setPostStep(post_step)
        try:
            ts.solve(U)
        except Exception as err:  # a hook's exception reaches us as the cause of a PETSc.Error
            cause = err.__cause__ if err.__cause__ is not None else err
            if isinstance(cause, PositivityError):
                raise RunStopped(f"realization {realization}: {cause}") from None
            if isinstance(cause, (Interrupted, RunStopped, KeyboardInterrupt)):
                raise cause from None
            raise
        finally:
            self.solver_defaults.clear()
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
