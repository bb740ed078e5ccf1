"""The batched exact schemes as a stepper: B members advance together in one set of numpy
arrays (metropolis.py, midpoint.py); the ranks share out the members.

Member k of a batch is realization k of the ensemble with its own random stream, so it
equals a single run of realization k whatever the batch size or the rank count.
"""

import numpy as np
from petsc4py import PETSc

from ..grid import Grid
from ..lattice import Lattice
from ..model import Blister
from ..noise import noise_level
from ..schedule import StepSchedule, save_times
from .blocks import BlockMidpoint
from .metropolis import Metropolis
from .midpoint import Midpoint


class BatchedStepper:
    """The members of this rank, in rounds of at most -blister_batch, on the noise
    intervals of -blister_dt (bridge level `level` when -blister_noise_dt is coarser), or
    of the steps of -blister_dt_doubling_times (schedule.StepSchedule)."""

    shared = False
    keeps_history = False

    def __init__(self, comm, params):
        self.params, self.comm = params, comm.tompi4py()
        self.kind = params["noise_scheme"]
        self.grid = grid = Grid.of(PETSc.COMM_SELF, params)
        self.lattice = lat = Lattice(grid.sizes, grid.spacing, grid.periodic)
        h0 = Blister(grid, params).initial_height().ravel()
        self.h_start = h0.copy()
        self.level = noise_level(params)
        kind = Metropolis if self.kind == "metropolis" else \
            BlockMidpoint if params["block_size"] else Midpoint
        self.schedule = StepSchedule(params)
        self.schemes = [kind(lat, params, h0[~lat.free], params["dt"])]
        for k in range(1, len(self.schedule.starts)):
            self.schemes.append(self.schemes[0].with_dt(params["dt"] * 2 ** k))
        self.units_end = int(np.round(save_times(params)[-1] / params["dt"]))
        self.members = np.zeros(0, dtype=int)

    @property
    def scheme(self):
        """The scheme of the first step."""
        return self.schemes[0]

    def rounds(self):
        p = self.params
        everyone = p["realization_first"] + np.arange(p["realizations"])
        mine = everyone[self.comm.rank::self.comm.size]
        rounds = -(-p["realizations"] // (self.comm.size * p["batch"]))
        return [mine[k * p["batch"]:(k + 1) * p["batch"]] for k in range(rounds)]

    def start(self, members, state=None):
        self.members = np.asarray(members)
        if state is None:
            self.h = np.tile(self.h_start[self.lattice.free], (len(self.members), 1))
            self.n = self.units = 0
            self.counts = np.zeros((3, len(self.members)), dtype=np.int64)
        else:
            self.h, self.counts = state["arrays"]["h"], state["arrays"]["counts"]
            self.n = int(state["attrs"]["step"])
            self.units = int(np.round(float(state["attrs"]["t"]) / self.params["dt"]))
            if len(self.counts) == 2:  # written before the moves were counted: one a step
                self.counts = np.vstack([np.full(len(self.members), self.n), self.counts])

    def advance(self, after_step):
        """Step to t_end. A step of piece k is sub-interval units >> k of level
        `level` - k of its noise interval (2^level units)."""
        level = self.level
        mask = (1 << level) - 1
        piece, lin = None, None
        while self.units < self.units_end:
            u = self.units
            k = self.schedule.piece(u)
            scheme = self.schemes[k]
            if k != piece:  # the step changed: linearize at the new one
                piece, lin = k, scheme.linearization(self.h)
            xi, zeta, uniform = scheme.inputs(self.members, u >> level, level - k,
                                              (u & mask) >> k)
            self.h, lin, tally = scheme.step(self.h, lin, xi, zeta, uniform)
            self.counts += tally
            self.n += 1
            self.units = u + (1 << k)
            after_step()

    @property
    def time(self):
        return self.units * self.params["dt"]

    @property
    def step(self):
        return self.n

    @property
    def finished(self):
        return self.units >= self.units_end

    def at_boundary(self):
        return True  # the schemes keep no state but h

    def heights(self, t):
        """Every node of each member (the save times are whole steps: t is now)."""
        full = np.tile(self.h_start, (len(self.h), 1))
        full[:, self.lattice.free] = self.h
        return full.reshape((len(full),) + tuple(reversed(self.grid.sizes)))

    def interventions(self):
        zero = np.zeros(len(self.members))
        return {"limited_faces": zero, "snes_failures": zero, "step_rejections": zero,
                "rejections": self.counts[1].astype(float),
                "nonpositive": self.counts[2].astype(float),
                "moves": self.counts[0].astype(float)}

    def state(self):
        return {"attrs": {"step": self.n, "t": self.time},
                "arrays": {"h": self.h, "counts": self.counts}}

    def restart_history(self):
        pass

    def progress(self):
        moves = max(self.counts[0].sum(), 1)
        return f" accepted={1 - self.counts[1].sum() / moves:.3f}"

    def describe(self):
        p = self.params
        blocks = f" blocks of {p['block_size']}" if p["block_size"] else ""
        doubling = "".join(f", {p['dt'] * 2 ** (k + 1):g} from t={t:g}"
                           for k, t in enumerate(p["dt_doubling_times"]))
        return (f"scheme={self.kind}{blocks} dt={p['dt']:g} (level {self.level}){doubling} "
                f"batch={p['batch']}")
