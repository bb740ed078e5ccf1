"""Banded linear algebra of the batched schemes, members stacked so that each member's
numbers do not depend on its batch: LAPACK's banded Cholesky (dpbtrf/dpbtrs) and dense
Cholesky for the frozen-mobility proposal, and a compiled banded LU with threshold partial
pivoting (one member at a time, inside the midpoint kernels) for its Newton solves."""

import math

import numpy as np
import scipy.sparse as sp
from numba import njit
from scipy.linalg import lapack

from .lattice import matvec

PIVOT_THRESHOLD = 0.1


def lu_width(kl):
    """Columns of a row of lu_factor's storage: i - kl .. i + 2 kl."""
    return 3 * kl + 1


class BandedCholesky:
    """Cholesky factors of shift I + dt Y D Y^T for a batch of face weights D, in LAPACK's
    lower band storage (dpbtrf/dpbtrs), members stacked along the band.

    Factors are held as (members, block, kd + 1) arrays, whose memory is the Fortran band
    array of the stacked members, so LAPACK works in place. Each member's block is padded
    with identity rows to a multiple of 32 columns: a member meets the same operations (and
    the same LAPACK blocking) wherever it sits in the stack, so its factors do not depend
    on the batch.
    """

    def __init__(self, Y):
        rows = Y.shape[0]
        i, j = sp.tril(abs(Y) @ abs(Y).T).nonzero()
        self.kd = kd = int(np.max(i - j))
        self.rows, self.block = rows, -(-(rows + kd) // 32) * 32
        parts = []
        for k in range(kd + 1):  # band row k: C[j + k, j] = sum_f Y[j + k, f] Y[j, f] d_f
            parts += [Y[k:].multiply(Y[:rows - k]).tocsr(), sp.csr_matrix((k, Y.shape[1]))]
        order = np.arange((kd + 1) * rows).reshape(kd + 1, rows).T.ravel()
        self.map = sp.vstack(parts).tocsr()[order]  # row j (kd + 1) + k: C[j + k, j]
        self.chunk = max(1, 2048 // self.block)

    def _bands(self, a, s):
        """The Fortran band array (kd + 1, stacked columns) of members s: s + chunk of a."""
        return a[s:s + self.chunk].reshape(-1, self.kd + 1).T

    def factor(self, d, shift, dt):
        """(factors, log det per member)."""
        members, kd, rows = d.shape[0], self.kd, self.rows
        ab = np.empty((members, self.block, kd + 1))
        ab[:, :rows] = dt * matvec(self.map, d).reshape(members, rows, kd + 1)
        ab[:, :rows, 0] += shift
        ab[:, rows:] = 0.0
        ab[:, rows:, 0] = 1.0
        for s in range(0, members, self.chunk):
            band = self._bands(ab, s)
            c, info = lapack.dpbtrf(band, lower=1, overwrite_ab=1)
            if info != 0:
                raise FloatingPointError(f"banded Cholesky failed (info {info})")
            if not np.shares_memory(c, ab):
                band[...] = c
        return ab, 2.0 * np.sum(np.log(ab[:, :rows, 0]), axis=-1)

    def solve(self, factors, b):
        """x with (shift I + dt C) x = b for each member's factors."""
        out = np.zeros((b.shape[0], self.block))
        out[:, :self.rows] = b
        for s in range(0, b.shape[0], self.chunk):
            x, info = lapack.dpbtrs(self._bands(factors, s), out[s:s + self.chunk].ravel(),
                                    lower=1, overwrite_b=1)
            out[s:s + self.chunk] = x.reshape(-1, self.block)
        return out[:, :self.rows]


class DenseCholesky:
    """The same for a periodic grid: dense matrices, one member at a time."""

    def __init__(self, Y):
        self.Y = Y.toarray()

    def factor(self, d, shift, dt):
        M = np.array([shift * np.eye(self.Y.shape[0]) + dt * (self.Y * row) @ self.Y.T
                      for row in d])
        logdet = 2.0 * np.sum(np.log(np.diagonal(np.linalg.cholesky(M), axis1=1, axis2=2)),
                              axis=-1)
        return np.linalg.inv(M), logdet

    def solve(self, factors, b):
        return (factors @ b[..., None])[..., 0]


@njit(cache=True)
def lu_factor(ab, piv, kl):
    """LU of the band (kl sub- and superdiagonals) in ab, in place: row i holds columns
    i - kl .. i + 2 kl (the fill-in of pivoting), (i, j) at ab[i, j - i + kl]; log |det|,
    -inf if singular. Threshold partial pivoting: a row is swapped in
    only where the diagonal is below PIVOT_THRESHOLD of the column's largest entry, so most
    factorizations keep the band and skip the fill-in columns. The pivots' product is kept
    as mantissa and exponent, scaled by frexp only when it nears the ends of the double range
    (scaling by 2^e rounds nothing): one log at the end instead of one per row."""
    F = ab.shape[0]
    mantissa, exponent, reach = 1.0, 0, kl
    for k in range(F):
        below = min(k + kl + 1, F)
        diagonal = abs(ab[k, kl])
        p, big = k, diagonal
        for i in range(k + 1, below):
            if abs(ab[i, k - i + kl]) > big:
                p, big = i, abs(ab[i, k - i + kl])
        if diagonal >= PIVOT_THRESHOLD * big:
            p, big = k, diagonal
        piv[k] = p
        if not big > 0.0:
            return -np.inf
        if p != k:
            reach = 2 * kl
            for j in range(k, min(k + reach, F - 1) + 1):
                t = ab[k, j - k + kl]
                ab[k, j - k + kl] = ab[p, j - p + kl]
                ab[p, j - p + kl] = t
        last = min(k + reach, F - 1)
        inverse = 1.0 / ab[k, kl]
        for i in range(k + 1, below):
            l = ab[i, k - i + kl] * inverse
            ab[i, k - i + kl] = l
            for j in range(k + 1, last + 1):
                ab[i, j - i + kl] -= l * ab[k, j - k + kl]
        mantissa *= big
        if not 1e-150 < mantissa < 1e150:
            mantissa, e = math.frexp(mantissa)
            exponent += e
    mantissa, e = math.frexp(mantissa)
    return np.log(mantissa) + (exponent + e) * np.log(2.0)


@njit(cache=True)
def lu_solve(ab, piv, b, kl):
    """b <- A^-1 b from lu_factor's LU."""
    F = ab.shape[0]
    for k in range(F):
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
        for i in range(k + 1, min(k + kl + 1, F)):
            b[i] -= ab[i, k - i + kl] * b[k]
    for k in range(F - 1, -1, -1):
        t = b[k]
        for j in range(k + 1, min(k + 2 * kl + 1, F)):
            t -= ab[k, j - k + kl] * b[j]
        b[k] = t / ab[k, kl]
