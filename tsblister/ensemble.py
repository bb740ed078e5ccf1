"""Ensembles: realizations first..first+M-1, each its own random stream, one after another,
with checkpoints and restarts."""

import sys
import time

from . import checkpoint as ckpt
from .simulation import Interrupted, RunStopped


class Checkpoints:
    """When to write a checkpoint: at the first step end at or past each multiple of K steps,
    when forced, and (noisy runs) every S seconds of wall time. Multiples of K, not K steps
    after the last one, so that a restarted run writes where the uninterrupted run does.

    A deterministic run restarts its multistep history at every multiple of K, written or
    not (Simulation.run), and the clock does not write it: its trajectory is one function
    of the options, not of -blister_checkpoint or the wall clock. (A noisy TS run takes
    one-step methods and keeps no history, so the clock may write anywhere.)"""

    def __init__(self, sim, params, output, runs, options_text):
        self.sim, self.output, self.runs = sim, output, runs
        self.path = params["checkpoint"]
        self.steps, self.seconds = params["checkpoint_steps"], params["checkpoint_seconds"]
        self.options_text = options_text
        self.next_due = None
        self.realization = None
        self.last_time = time.monotonic()
        self.comm = sim.grid.da.comm.tompi4py()

    def __call__(self, ts, tracker, force=False):
        """Write a checkpoint if one is due; True if it did."""
        step = ts.getStepNumber()
        if self.realization != self.sim.realization:  # a new (or the restored) realization
            self.realization = self.sim.realization
            self.next_due = self._after(step - 1)
        regular = bool(self.steps) and step >= self.next_due
        if regular:
            self.next_due = self._after(step)
        noisy = self.sim.params["N"] > 0
        clock = False
        if self.path and self.seconds and noisy and not (force or regular):  # rank 0's clock,
            clock = self.comm.bcast(time.monotonic() - self.last_time >= self.seconds, root=0)
        wrote = bool(self.path) and (force or regular or clock)  # for every rank alike
        if wrote:
            ckpt.write(self.path, self.sim, ts, tracker, self.runs, self.output.restarts,
                       self.options_text)
            self.last_time = time.monotonic()
        return wrote

    def _after(self, step):
        return (step // self.steps + 1) * self.steps if self.steps else float("inf")


def run_ensemble(sim, output, params, options_text, resume=None, world=None):
    """Run the realizations of `sim` (continuing `resume`); write each as it completes.

    With -blister_ensemble_groups G > 1, `world` is the whole communicator and `sim` lives
    on one of G groups of ranks; group g runs realizations first + g, first + g + G, ...
    in rounds, and after each round world rank 0 gathers and writes what the groups did.
    """
    m, first = params["realizations"], params["realization_first"]
    groups = params["ensemble_groups"]
    rank0 = (world.Get_rank() if world is not None else sim.grid.da.comm.getRank()) == 0
    runs = [] if resume is None else list(resume["runs"])
    checkpoints = Checkpoints(sim, params, output, runs, options_text)
    started = time.perf_counter()
    done_before = len(runs)
    if groups > 1:
        color = world.Get_rank() // (world.Get_size() // groups)
        group_rank0 = sim.grid.da.comm.getRank() == 0
        for start in range(0, m, groups):
            k = start + color
            mine, error = None, None
            if k < m:
                try:
                    tracker = sim.run(first + k, progress=False)
                except (RunStopped, Interrupted) as err:  # every group must hear of it
                    error = err
                else:
                    if group_rank0:
                        mine = {"realization": first + k, "rows": tracker.arrays(),
                                "snapshots": tracker.snapshots}
            errors = [e for e in world.allgather(None if error is None else
                                                 (type(error).__name__, str(error)))
                      if e is not None]
            if errors:
                kind, message = errors[0]
                if kind == "Interrupted":
                    raise Interrupted(message, True)
                raise RunStopped(message)
            gathered = world.gather(mine, root=0)
            if rank0:
                runs.extend(sorted((g for g in gathered if g is not None),
                                   key=lambda r: r["realization"]))
                output.ensemble(runs)
                _progress(params, runs, m, started, 0)
        return
    for k in range(len(runs), m):
        r = first + k
        state = resume if resume is not None and resume["realization"] == r else None
        tracker = sim.run(r, stream=output if m == 1 else None, progress=m == 1,
                          resume=state, checkpoint=checkpoints)
        if m == 1:
            return
        runs.append({"realization": r, "rows": tracker.arrays(), "snapshots": tracker.snapshots})
        output.ensemble(runs)
        if rank0:
            _progress(params, runs, m, started, done_before)


def _progress(params, runs, m, started, done_before):
    if params["quiet"]:
        return
    wall = time.perf_counter() - started
    done = len(runs)
    left = wall / max(done - done_before, 1) * (m - done)
    rows = runs[-1]["rows"]
    print(f"realization {runs[-1]['realization']} done ({done}/{m}): "
          f"R(t_end)={rows['R'][-1]:.5g} H(t_end)={rows['H'][-1]:.5g} "
          f"limited={rows['limited_faces'][-1]:.0f} wall={wall:.1f}s left~{left:.0f}s",
          file=sys.stdout, flush=True)
