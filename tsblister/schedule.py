"""When things happen in a run: the noisy runs' steps, the save times, the checkpoints, the
stops and the signals.

The driver (run.py) asks these after every step; none but StepSchedule changes the steps.
"""

import bisect
import signal
import time

import numpy as np

_SIGNAL = {"number": 0}


def catch_signals():
    """SIGTERM and SIGINT (a wall-time limit, Ctrl-C) end the run at the next step end where
    it can stop."""
    def handler(number, frame):
        _SIGNAL["number"] = number
    for number in (signal.SIGTERM, signal.SIGINT):
        signal.signal(number, handler)


def signalled():
    """The signal caught so far on this rank (0: none)."""
    return _SIGNAL["number"]


class StepSchedule:
    """The fixed steps of a noisy run: -blister_dt, doubled at each of
    -blister_dt_doubling_times (options.check_doubling_times). Time is counted in units of
    -blister_dt, an integer, so that every step's place in the Brownian tree is exact:
    piece k (from the k-th doubling time on) steps 2^k units."""

    def __init__(self, params):
        self.dt = params["dt"]
        self.starts = [0] + [int(round(t / self.dt)) for t in params["dt_doubling_times"]]

    def piece(self, units):
        """The piece that the step starting at `units` belongs to."""
        return bisect.bisect_right(self.starts, units) - 1

    def round_up(self, t):
        """The first step end at or after t."""
        units = t / self.dt
        step = 2 ** max(bisect.bisect_left(self.starts, units - 1e-9) - 1, 0)
        return np.ceil(units / step - 1e-9) * step * self.dt


def save_times(params):
    """The save times: log- or evenly spaced up to t_end (t = 0 is recorded as well); with
    noise, rounded up to step ends, as t_end is."""
    t_end, n = params["t_end"], params["nsave"]
    if params["save"] == "linear":
        times = np.linspace(t_end / n, t_end, n)
    else:
        first = min(params["t_save_first"], t_end)
        times = np.geomspace(first, t_end, n) if n > 1 else np.array([t_end])
    if params["N"] > 0:
        steps = StepSchedule(params)
        times = np.unique([steps.round_up(t) for t in times])
    return times


class Checkpoints:
    """When to write a checkpoint: at the first step end, where the stepper may stop, at or
    past each multiple of K = -blister_checkpoint_steps steps of a round (multiples, not K
    steps after the last one, so that a restarted run writes where the uninterrupted run
    does), and, unless the stepper keeps a history, every S = -blister_checkpoint_seconds
    of wall time. A stepper that keeps a history restarts it at every multiple of K,
    written or not, so that its trajectory is one function of the options, not of
    -blister_checkpoint or the wall clock; on a signal it keeps its last regular checkpoint
    (`last_regular`, a step, or None) rather than write one where the uninterrupted run
    did not restart."""

    def __init__(self, params, keeps_history):
        self.path, self.keeps_history = params["checkpoint"], keeps_history
        self.steps, self.seconds = params["checkpoint_steps"], params["checkpoint_seconds"]
        self.next_due = float("inf")
        self.last_time = time.monotonic()
        self.last_regular = None

    def start_round(self, step):
        self.next_due = self._after(step)

    def regular(self, step):
        """Whether a multiple of K is due at `step` (and on to the next one if so)."""
        due = bool(self.steps) and step >= self.next_due
        if due:
            self.next_due = self._after(step)
        return due

    def clock(self):
        """This rank's clock says a checkpoint is due (the driver takes any rank's)."""
        return bool(self.path and self.seconds and not self.keeps_history and
                    time.monotonic() - self.last_time >= self.seconds)

    def wrote(self, step, regular):
        self.last_time = time.monotonic()
        if regular:
            self.last_regular = step

    def restarts_history(self, step, wrote):
        return self.keeps_history and (wrote or (bool(self.steps) and step % self.steps == 0))

    def _after(self, step):
        return (step // self.steps + 1) * self.steps if self.steps else float("inf")
