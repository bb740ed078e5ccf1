"""Scalar diagnostics of a state, reduced over all ranks.

mass = int h dx (trapezoidal weights; conserved by the scheme), H = max h, and the
second-moment radius of the blister above the film (physics notes; the paper's first
moment is identically zero):

    X = int x b dx / int b dx,   R^2 = int |x - X|^2 b dx / int b dx,   b = (h - eps)_+.

For the self-similar profiles R is the front position divided by sqrt(7) (1D) or 2 (2D).
"""

import numpy as np
from mpi4py import MPI

from .grid import H

NAMES = ("mass", "H", "R", "X")


class Diagnostics:
    def __init__(self, grid, eps):
        self.grid = grid
        self.eps = eps
        self.weights = grid.quadrature_weights()
        self.mesh = [np.broadcast_to(c, self.weights.shape) for c in grid.mesh()]
        self.comm = grid.da.comm.tompi4py()

    def __call__(self, U):
        """{'mass', 'H', 'R', 'X'} of the global Vec U (X: float in 1D, (x, y) in 2D)."""
        h = self.grid.owned(U)[..., H]
        b = np.maximum(h - self.eps, 0.0) * self.weights
        sums = [np.sum(h * self.weights), np.sum(b)]
        sums += [np.sum(b * x) for x in self.mesh]
        sums += [np.sum(b * x * x) for x in self.mesh]
        sums = self.comm.allreduce(np.array(sums), op=MPI.SUM)
        hmax = self.comm.allreduce(float(h.max()) if h.size else -np.inf, op=MPI.MAX)
        mass, vol = sums[0], sums[1]
        d = self.grid.dim
        if vol > 0:
            centre = sums[2:2 + d] / vol
            r2 = float(np.sum(sums[2 + d:] / vol - centre ** 2))
        else:
            centre, r2 = np.full(d, np.nan), np.nan
        return {"mass": float(mass), "H": hmax, "R": float(np.sqrt(max(r2, 0.0))),
                "X": float(centre[0]) if d == 1 else centre.copy()}
