"""The driver: one run of any stepper (steppers/), from its first save to its file.

`Run` owns what every stepper shares: the schedule (saves, snapshots, checkpoints,
-blister_stop_at, signals; schedule.py), the rows and snapshots of the current round's
members, the diagnostics (diagnostics.py), the wall watch, the progress lines, the
checkpoints (checkpoint.py) and the output (output.py). It drives the stepper round by
round:

    for each round of this rank's members:
        stepper.start(members)             (or its part of a checkpoint)
        record t = 0
        stepper.advance(after_step)        after each step: the saves it reached, then,
                                           where it may stop, a checkpoint and a stop
        the round's Records -> world rank 0 -> output.ensemble
"""

import sys
import time
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from . import checkpoint
from .diagnostics import NAMES as DIAGNOSTICS, Diagnostics, WallWatch
from .schedule import Checkpoints, save_times, signalled
from .steppers import INTERVENTIONS


class RunStopped(Exception):
    """The run could not go on; the message says where and why."""


class Interrupted(Exception):
    """A signal or -blister_stop_at ended the run after a checkpoint (if one was asked for)."""

    def __init__(self, message, signalled):
        super().__init__(message)
        self.signalled = signalled


@dataclass
class Record:
    """A finished member: its rows {name: array over the saves} and snapshots {t, h}."""
    realization: int
    rows: dict
    snapshots: dict


class Run:
    """The realizations of `params` on `stepper`, written to `output` (None: kept in
    memory). `world` is every rank of the run (default: the stepper's), over which the
    rounds' records are gathered to rank 0; `resume` is a checkpoint.read state."""

    def __init__(self, stepper, params, output=None, options_text="", world=None,
                 resume=None):
        self.stepper, self.params, self.output = stepper, params, output
        self.options_text = options_text
        self.world = world if world is not None else stepper.comm
        self.restarts = 0 if output is None else output.restarts
        self.reports = not stepper.shared or stepper.comm.rank == 0
        self.diagnostics = Diagnostics.of(stepper.grid, params)
        self.times = save_times(params)
        self.watch = WallWatch(params, RunStopped, stepper.comm)
        self.checkpoints = Checkpoints(params, stepper.keeps_history)
        if resume is not None and params["restart"] == params["checkpoint"]:
            self.checkpoints.last_regular = int(resume["part"]["attrs"]["step"])
        self.resume = resume
        self.runs = [] if resume is None else list(resume["runs"])
        self.started = time.perf_counter()

    # ----- the rounds -----
    def execute(self):
        """Run every round (continuing `resume`); returns the records (on world rank 0)."""
        p, world = self.params, self.world
        rounds = self.stepper.rounds()
        first = 0 if self.resume is None else self.resume["round"]
        done_before = len(self.runs)
        for k in range(first, len(rounds)):
            state = self.resume["part"] if self.resume is not None and k == first else None
            error, records = None, []
            try:
                records = self.round(k, rounds[k], state, len(rounds))
            except (RunStopped, Interrupted) as err:  # every rank must hear of it
                error = err
            heard = [e for e in world.allgather(
                None if error is None else (type(error).__name__, str(error))) if e]
            if error is not None:
                raise error
            if heard:
                kind, message = heard[0]
                raise Interrupted(message, True) if kind == "Interrupted" else \
                    RunStopped(message)
            everyone = world.gather(records if self.reports else [], root=0)
            if world.rank == 0:
                new = [r for part in everyone for r in part]
                self.runs = sorted(self.runs + new, key=lambda r: r.realization)
                if p["realizations"] > 1:
                    if self.output is not None:
                        self.output.ensemble(self.runs)
                    self._round_line(k, len(rounds), done_before, new)
        return self.runs

    def round(self, k, members, state=None, count=1):
        """Integrate one round of members to t_end; their Records on a reporting rank."""
        s = self.stepper
        self.k, self.count, self.members = k, count, [int(r) for r in members]
        s.start(members, state)
        if state is None:
            self.rows = {key: [] for key in ("t",) + DIAGNOSTICS + INTERVENTIONS}
            self.snaps = [{"t": [], "h": []} for _ in self.members]
            self.next = 0
        else:
            self.rows = {key: list(v) for key, v in state.get("rows", {}).items()}
            self.snaps = state.get("snapshots", [])  # none on a rank that does not report
            self.next = int(state["attrs"]["next"])
        if not self.members and s.shared:  # a whole group without a member this round
            return []
        if state is None:
            self._record(0.0)
        self.checkpoints.start_round(s.step)
        s.advance(self._after_step)
        if self.next < len(self.times):
            raise RunStopped(f"{self._who()} stopped at t={s.time:.6e} after {s.step} steps, "
                             f"before t_end")
        if not self.reports:
            return []
        return [Record(r, {key: np.array([row[i] for row in v]) for key, v in self.rows.items()},
                       self.snaps[i]) for i, r in enumerate(self.members)]

    # ----- after each step -----
    def _after_step(self):
        s, p = self.stepper, self.params
        t = s.time
        while self.next < len(self.times) and self.times[self.next] <= t * (1 + 1e-12):
            t_save = self.times[self.next]
            self._record(t if abs(t_save - t) <= 1e-12 * t else t_save)
            self.next += 1
        if s.finished or not s.at_boundary():
            return
        step, ck = s.step, self.checkpoints
        regular = ck.regular(step)
        flags = np.array([signalled(), int(ck.clock())])
        s.comm.Allreduce(MPI.IN_PLACE, flags, op=MPI.MAX)  # every rank acts alike
        signal, clock = int(flags[0]), bool(flags[1])
        stop = bool(signal) or (p["stop_at"] > 0 and t >= p["stop_at"] * (1 - 1e-12))
        # A stepper with a history stops at the next regular checkpoint after stop_at,
        # where the uninterrupted run restarts its history too.
        kept = bool(signal) and s.keeps_history and ck.last_regular is not None
        force = (bool(signal) and not kept) or (stop and not s.keeps_history)
        wrote = bool(ck.path) and (force or regular or clock)
        if wrote:
            checkpoint.write(ck.path, self)
            ck.wrote(step, regular)
        if ck.restarts_history(step, wrote):
            s.restart_history()
        if stop and not signal and s.keeps_history and ck.path and not wrote:
            stop = False
        if stop:
            why = f"signal {signal}" if signal else f"-blister_stop_at {p['stop_at']:g}"
            if kept and not wrote:
                why += f"; the checkpoint is the last regular one, at step {ck.last_regular}"
            raise Interrupted(f"{self._who()} stopped at t={t:.6e} after {step} steps ({why})",
                              bool(signal))

    def _record(self, t):
        """One row of every member at save time t (collective over the stepper's ranks)."""
        s, p = self.stepper, self.params
        h = s.heights(t)
        counts = s.interventions()
        gaps = []
        if self.reports:
            values = self.diagnostics(h)
            values.update(counts)
            gaps = list(values["wall_gap"])
            self.rows["t"].append(np.full(len(self.members), t))
            for key in DIAGNOSTICS + INTERVENTIONS:
                self.rows[key].append(np.array(values[key]))
            snap = bool(p["snapshot_every"]) and \
                (len(self.rows["t"]) - 1) % p["snapshot_every"] == 0
            if snap:
                for i, kept in enumerate(self.snaps):
                    kept["t"].append(t)
                    kept["h"].append(h[i])
            if self.output is not None and p["realizations"] == 1 and self.members:
                self.output.append_row(t, {key: v[0] for key, v in values.items()},
                                       h[0] if snap else None, snap)
            self._save_line(t, values)
        seen = s.comm.allgather((self.members if self.reports else [], gaps))
        self.watch(t, [r for who, _ in seen for r in who], [g for _, gs in seen for g in gs])

    # ----- progress lines -----
    def _who(self):
        return f"realization {self.members[0]}" if len(self.members) == 1 else \
            f"round {self.k + 1}"

    def _save_line(self, t, values):
        """A line a save, for a single run or a round of several members (world rank 0)."""
        p = self.params
        several = len(self.members) > 1
        if p["quiet"] or self.world.rank != 0 or not (several or p["realizations"] == 1):
            return
        if several:  # the means are of the members world rank 0 holds
            whose = "rank 0's " if self.world.size > 1 else ""
            line = (f"t={t:.4e} round {self.k + 1}/{self.count}, {whose}{len(self.members)} "
                    f"members: <R>={np.mean(values['R']):.5g} "
                    f"<front>={np.mean(values['front']):.5g}")
        else:
            line = (f"t={t:.4e} mass={values['mass'][0]:.10g} H={values['H'][0]:.5g} "
                    f"R={values['R'][0]:.5g} front={values['front'][0]:.5g}")
        line += self.stepper.progress()
        limited = float(np.sum(values["limited_faces"]))
        if limited:
            line += f" limited={limited:.0f}"
        print(f"{line} wall={time.perf_counter() - self.started:.2f}s", flush=True)

    def _round_line(self, k, count, done_before, new):
        """A line a round of an ensemble: what is done and the time left (world rank 0)."""
        if self.params["quiet"] or not new:
            return
        m, done = self.params["realizations"], len(self.runs)
        wall = time.perf_counter() - self.started
        left = wall / max(done - done_before, 1) * (m - done)
        print(f"round {k + 1}/{count} done ({done}/{m} realizations): "
              f"<R>(t_end)={np.mean([r.rows['R'][-1] for r in new]):.5g} "
              f"<H>(t_end)={np.mean([r.rows['H'][-1] for r in new]):.5g} "
              f"wall={wall:.1f}s left~{left:.0f}s", file=sys.stdout, flush=True)


def integrate(stepper, realization=0):
    """One realization on `stepper`, in memory (no output, no checkpoint): its Record on
    the reporting rank, None elsewhere. For tests and benchmarks."""
    params = dict(stepper.params, quiet=True, checkpoint="", stop_at=0.0)
    records = Run(stepper, params).round(0, [realization])
    return records[0] if records else None
