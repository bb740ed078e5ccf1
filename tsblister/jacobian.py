"""The assembled analytic Jacobian of `Blister.ifunction` (-blister_jacobian analytic).

J = dF/dU + shift dF/dUdot for the residual exactly as model.py writes it: interior rows,
the pinned boundary rows (h_t = 0, psi = 0, p = p of the inward neighbour), closed faces,
the periodic wrap (through the DMDA's ghost nodes), both face mobilities, the adhesion
pressure, the Ito drift, the faded implicit noise source (noise.FaceNoise.source) and the
stage noise of ts_midpoint (noise.MidpointNoise.source).

The sparsity pattern is built once, in DMDA ghosted-local indices, as COO entries that may
repeat (PETSc sums repeated entries): each face contributes its own entries to its two nodes'
h rows. Explicit zeros complete the DMDA's full stencil, the pattern of the FD matrix (LU is
about twice as slow on the sparser exact pattern), unless -blister_jacobian_pattern exact
leaves them out (multigrid). Every call then only computes the values and hands them to
Mat.setValuesCOO (AIJ) or, in 3 x 3 node blocks, to Mat.setValuesBlockedCSR (BAIJ, 2D); the
face terms are compiled (`_face_kernel`), the rest is numpy. Only owned rows are assembled;
columns may be ghost nodes.
The NaN domain check of the residual (h <= 0) has no derivative and is ignored.
"""

import numpy as np
from numba import njit
from petsc4py import PETSc

from .grid import H, PSI, P
from .model import _pair
from .noise import FaceNoise, MidpointNoise


def mobility_derivatives(kind):
    """(m, dm/da, dm/db) of the face mobility m(a, b) of model.mobility."""
    if kind == "arithmetic":
        return (lambda a, b: 0.5 * (a ** 3 + b ** 3),
                lambda a, b: 1.5 * a ** 2,
                lambda a, b: 1.5 * b ** 2)
    if kind == "entropy":
        return (lambda a, b: 2.0 * a ** 2 * b ** 2 / (a + b),
                lambda a, b: 2.0 * a * b ** 2 * (a + 2.0 * b) / (a + b) ** 2,
                lambda a, b: 2.0 * a ** 2 * b * (b + 2.0 * a) / (a + b) ** 2)
    raise ValueError(kind)


@njit(cache=True)
def mobility_point(a, b, entropy):
    """(m, dm/da, dm/db) of model.mobility at one face, compiled (`mobility_derivatives`)."""
    if entropy:
        s = a + b
        return (2.0 * a * a * b * b / s, 2.0 * a * b * b * (a + 2.0 * b) / (s * s),
                2.0 * a * a * b * (b + 2.0 * a) / (s * s))
    return 0.5 * (a ** 3 + b ** 3), 1.5 * a * a, 1.5 * b * b


@njit(cache=True)
def skew_point(a, b, entropy):
    """(ds/da, ds/db) of model.mobility_skew s = dm/da - dm/db at one face, compiled."""
    if entropy:
        s2 = (a + b) * (a + b)
        return (4.0 * b * (b * b - 2.0 * a * b - a * a) / s2,
                4.0 * a * (b * b + 2.0 * a * b - a * a) / s2)
    return 3.0 * a, -3.0 * b


@njit(cache=True)
def _face_kernel(h_lo, h_hi, p_lo, p_hi, inv_dx, entropy, ito, xi, rate, out):
    """out[0], out[1], out[2] = dQ/dh_lo, dQ/dh_hi, dQ/dp_hi on (2D) face arrays: the flux
    m (p_hi - p_lo)/dx, the Ito drift's ito s/dx and ts_midpoint's rate xi sqrt(m) (rate 0:
    none). One pass over the faces: the numpy form took a dozen temporaries a term."""
    for i in range(h_lo.shape[0]):
        for j in range(h_lo.shape[1]):
            a, b = h_lo[i, j], h_hi[i, j]
            m, m_a, m_b = mobility_point(a, b, entropy)
            grad = (p_hi[i, j] - p_lo[i, j]) * inv_dx
            lo, hi = m_a * grad, m_b * grad
            if ito != 0.0:
                s_a, s_b = skew_point(a, b, entropy)
                lo += ito * inv_dx * s_a
                hi += ito * inv_dx * s_b
            if rate != 0.0 and xi[i, j] != 0.0:
                half = rate * xi[i, j] / (2.0 * np.sqrt(m))
                lo += half * m_a
                hi += half * m_b
            out[0, i, j], out[1, i, j], out[2, i, j] = lo, hi, m * inv_dx


def adhesion_derivative(h, vdw, spring):
    """d p_adhesion / dh of model.adhesion_pressure: -vdw/h^4 + spring."""
    d = 0.0
    if vdw:
        d = d - vdw / h ** 4
    if spring:
        d = d + spring
    return d


def fade_derivative(h, h0, floor):
    """dr/dh of the noise fade r = clip(h/(floor h0), 0, 1) (1 where h0 <= 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(h0 > 0, 1.0 / (floor * h0), 0.0)
    s = h * scale
    return np.where((s > 0) & (s < 1), scale, 0.0)


NO_NOISE = np.zeros((1, 1))  # _face_kernel's xi without the stage noise


def _shifted(a, axis, offset):
    """The interior block of a ghosted array moved by `offset` nodes along `axis`."""
    idx = [slice(1, -1)] * a.ndim
    n = a.shape[axis]
    idx[axis] = slice(1 + offset, n - 1 + offset)
    return a[tuple(idx)]


class AnalyticJacobian:
    """TS IJacobian callback with its matrix (`matrix`, from the DMDA: AIJ filled by COO,
    BAIJ by block CSR)."""

    def __init__(self, problem, rebuild_its=0, newton=None, reuse=0.0):
        self.problem = problem
        self.full_stencil = problem.params["jacobian_pattern"] == "full"
        self.rebuild_its, self.refreshed, self.fresh_its = rebuild_its, 0, None
        self.newton, self.reuse = newton, reuse
        self.assembled, self.shift = 0, None
        self.grid = g = problem.grid
        self.dim = g.dim
        self.entropy = problem.params["mobility"] == "entropy"
        self.local = g.da.createLocalVec()
        # Local node index of every node of the padded ghosted block; -1 on the padding
        # at a physical boundary, which the DMDA's local vector does not hold.
        nodes = np.arange(int(np.prod(g.local_shape[:-1]))).reshape(g.local_shape[:-1])
        self.node = np.pad(nodes, g.pad[:-1], constant_values=-1)
        shape = self.node.shape
        core = (slice(1, -1),) * self.dim
        owned = np.zeros(shape, bool)
        owned[core] = True
        boundary = np.zeros(shape, bool)
        boundary[core] = problem.boundary
        self.owned, self.interior = owned, owned & ~boundary
        self.boundary_core = problem.boundary
        # Inward neighbour of each pinned boundary node, written in slab order as the
        # residual does (a corner takes the last slab's, its x neighbour).
        self.neighbour = np.full(g.owned_shape[:-1], -1)
        for own, nb in g.boundary_slabs:
            self.neighbour[own] = self.node[nb]
        self.free = ~problem.boundary  # the nodes conserve_mass shifts
        self.comm = g.da.comm.tompi4py()
        self.n_free = self.comm.allreduce(int(self.free.sum()))
        # Faces that carry flux (model.flux_divergence zeroes the closed ones).
        self.open = []
        for axis in range(self.dim):
            lo, _ = _pair(self.node, axis, self.dim)
            o = np.ones(lo.shape, bool)
            for ax, k in g.closed_faces:
                if ax == axis:
                    idx = [slice(None)] * self.dim
                    idx[axis] = k
                    o[tuple(idx)] = False
            self.open.append(o)
        self._pattern()

    # ----- the entries -----
    def _blocks(self, gu, shift):
        """Yield (row field, row nodes, row mask, column field, column nodes, values).

        The same blocks in the same order on every call; masks are static. Values may be
        scalars (broadcast to the node arrays).
        """
        g, dim, node, s = self.grid, self.dim, self.node, self.grid.spacing
        core = (slice(1, -1),) * dim
        c = node[core]
        every = self.owned[core]
        inner = self.interior[core]
        h = gu[..., H]
        # d/dUdot of the h rows (interior and boundary), and the unit diagonals of psi, p.
        yield H, c, every, H, c, shift
        yield PSI, c, every, PSI, c, 1.0
        yield P, c, every, P, c, 1.0
        # h rows: -D(Q) of the face quantity Q (`_face_derivatives`).
        for axis, (dq_dh_lo, dq_dh_hi, dq_dp_hi) in enumerate(self._face_derivatives(gu)):
            dx = s[dim - 1 - axis]
            n_lo, n_hi = _pair(node, axis, dim)
            ok_lo, ok_hi = _pair(self.interior, axis, dim)
            o = self.open[axis]
            for rows, ok, sign in ((n_lo, ok_lo, -1.0 / dx), (n_hi, ok_hi, 1.0 / dx)):
                yield H, rows, ok & o, H, n_lo, sign * dq_dh_lo
                yield H, rows, ok & o, H, n_hi, sign * dq_dh_hi
                yield H, rows, ok & o, P, n_lo, -sign * dq_dp_hi
                yield H, rows, ok & o, P, n_hi, sign * dq_dp_hi
        # psi rows: psi - lap h; p rows: p - lap psi - p_adhesion(h).
        diag = sum(2.0 / dx ** 2 for dx in s)
        yield PSI, c, inner, H, c, diag
        yield P, c, inner, PSI, c, diag
        for axis in range(dim):
            dx2 = s[dim - 1 - axis] ** 2
            for offset in (-1, 1):
                nb = _shifted(node, axis, offset)
                yield PSI, c, inner, H, nb, -1.0 / dx2
                yield P, c, inner, PSI, nb, -1.0 / dx2
        vdw, spring, _ = self.problem.adhesion
        if vdw or spring:
            yield P, c, inner, H, c, -adhesion_derivative(h[core], vdw, spring)
        # Pinned boundary: p rows p - p(inward neighbour) (psi and h rows are diagonals).
        if g.boundary_slabs:
            yield P, c, self.boundary_core, P, self.neighbour, -1.0

    def _face_derivatives(self, gu):
        """Per axis, (dQ/dh_lo, dQ/dh_hi, dQ/dp_hi = -dQ/dp_lo) of the face quantity
        Q = m(h_lo, h_hi)(p_hi - p_lo)/dx + noise + the Ito drift's (N^2/(2 dV)) s/dx."""
        g, dim, s = self.grid, self.dim, self.grid.spacing
        h, p = gu[..., H], gu[..., P]
        noise = self._noise()
        ito = 0.5 * self.problem.params["N"] ** 2 / g.dV * self.problem.ito_scale \
            if self.problem.ito else 0.0
        as_2d = (lambda a: a[None, :]) if dim == 1 else (lambda a: a)
        for axis in range(dim):
            h_lo, h_hi = _pair(h, axis, dim)
            p_lo, p_hi = _pair(p, axis, dim)
            out = np.empty((3,) + h_lo.shape)
            xi, rate = ((as_2d(noise.xi[axis]), noise.rate)
                        if isinstance(noise, MidpointNoise) else (NO_NOISE, 0.0))
            _face_kernel(as_2d(h_lo), as_2d(h_hi), as_2d(p_lo), as_2d(p_hi),
                         1.0 / s[dim - 1 - axis], self.entropy, ito, xi, rate,
                         out.reshape((3,) + as_2d(h_lo).shape))
            dq_dh_lo, dq_dh_hi, dq_dp_hi = out
            if noise is not None and not isinstance(noise, MidpointNoise):
                q = noise[1][axis]
                r_lo, r_hi = _pair(fade_derivative(h, noise[0], noise[2]), axis, dim)
                dq_dh_lo += np.where(q > 0, 0.0, q * r_lo)
                dq_dh_hi += np.where(q > 0, q * r_hi, 0.0)
            yield dq_dh_lo, dq_dh_hi, dq_dp_hi

    def _noise(self):
        """The MidpointNoise of ts_midpoint, or (h at the interval start, frozen face fluxes,
        floor) of the implicit noise source."""
        source = self.problem.noise_source
        if source is None:
            return None
        noise = getattr(source, "__self__", None)
        if not isinstance(noise, FaceNoise):
            raise TypeError("analytic Jacobian: problem.noise_source must be FaceNoise.source")
        if isinstance(noise, MidpointNoise):
            return noise
        h0, fluxes = noise.frozen
        return h0, fluxes, noise.floor

    def _pattern(self):
        """COO rows and columns (ghosted-local dof indices) and the entries kept per block."""
        shape = self.node.shape + (3,)
        rows, cols, self.keep = [], [], []
        for rf, rn, ok, cf, cn, _ in self._blocks(np.ones(shape), 1.0):
            keep = np.broadcast_to(ok, rn.shape) & (rn >= 0) & (cn >= 0)
            idx = np.flatnonzero(keep)
            self.keep.append(idx)
            rows.append(3 * rn.ravel()[idx] + rf)
            cols.append(3 * cn.ravel()[idx] + cf)
        # Explicit zeros fill in the DMDA's full stencil (all 3 x 3 field couplings at the
        # star points), as in the FD matrix: its rows come in identical triples, which the
        # LU factorization runs twice as fast on (I-nodes) as on the sparser exact pattern.
        core = (slice(1, -1),) * self.dim
        points = [self.node[core]] + [_shifted(self.node, axis, offset)
                                      for axis in range(self.dim) for offset in (-1, 1)]
        c = self.node[core].ravel()
        for nb in points if self.full_stencil else ():
            ok = nb.ravel() >= 0
            for rf in range(3):
                for cf in range(3):
                    rows.append(3 * c[ok] + rf)
                    cols.append(3 * nb.ravel()[ok] + cf)
        self.n_zeros = sum(r.size for r in rows) - sum(k.size for k in self.keep)
        self.rows = np.concatenate(rows).astype(PETSc.IntType)
        self.cols = np.concatenate(cols).astype(PETSc.IntType)
        self.matrix = self.grid.da.createMat()
        self.blocked = "baij" in self.matrix.getType()
        if self.blocked:
            self._block_pattern()
        else:  # `values` writes the COO values into one buffer
            self._values = np.zeros(self.rows.size)
            self.matrix.setPreallocationCOOLocal(self.rows.copy(), self.cols.copy())
        self.matrix.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)

    def _block_pattern(self):
        """-dm_mat_type baij (2D): the pattern as 3 x 3 node blocks in block CSR, and the
        values computed block-wise into a dense array B[row field, column field, star point,
        owned node] over the star (the node, then -1 and +1 along each axis): the entries
        that do not depend on the state (`_blocks`' scalars: unit diagonals, Laplacians,
        pinned p rows) are set once, `block_values` adds the h rows' face terms, the shift
        and the adhesion, and `from_star` picks the pattern's blocks from B in CSR order.
        BAIJ factors and solves about twice as fast as AIJ (docs/performance.md)."""
        nodes = self.node.max() + 1
        keys, block = np.unique((self.rows // 3) * nodes + self.cols // 3, return_inverse=True)
        core = (slice(1, -1),) * self.dim
        # Owned rows in global block indices (the rank's contiguous range, in the order of
        # its local nodes): Mat.setValuesBlockedCSR inserts block by block, and global
        # indices spare every insertion the local-to-global map (half the time at 81^2).
        owned = self.node[core].ravel().astype(PETSc.IntType)
        counts = np.bincount(keys // nodes, minlength=nodes)
        if counts.sum() != counts[owned].sum():
            raise RuntimeError("analytic Jacobian: a block row off the owned nodes")
        self.csr_i = np.concatenate(([0], np.cumsum(counts[owned]))).astype(PETSc.IntType)
        lgmap = self.matrix.getLGMap()[0]
        start = self.matrix.getOwnershipRange()[0] // 3
        if np.any(lgmap.applyBlock(owned) != start + np.arange(owned.size)):
            raise RuntimeError("analytic Jacobian: owned rows out of the global order")
        self.csr_j = lgmap.applyBlock((keys % nodes).astype(PETSc.IntType))
        star = [self.node[core]] + [_shifted(self.node, axis, offset)
                                    for axis in range(self.dim) for offset in (-1, 1)]
        self.from_star = np.full(keys.size, -1)
        for k, nb in enumerate(star):
            ok = nb.ravel() >= 0
            key = owned[ok] * nodes + nb.ravel()[ok]
            at = np.searchsorted(keys, key)
            found = (at < keys.size) & (keys[np.minimum(at, keys.size - 1)] == key)
            if np.any(self.from_star[at[found]] >= 0):
                raise RuntimeError("analytic Jacobian: two star points share a block")
            self.from_star[at[found]] = k * owned.size + np.flatnonzero(ok)[found]
        if np.any(self.from_star < 0):
            raise RuntimeError("analytic Jacobian: a block off the star")
        self.B = np.zeros((3, 3, len(star)) + self.grid.owned_shape[:-1])
        real = self.rows.size - self.n_zeros  # the explicit zeros come last
        at = (3 * (self.rows[:real] % 3) + self.cols[:real] % 3) * (len(star) * owned.size) \
            + self.from_star[block[:real]]
        static = np.zeros(self.B.size)
        first = 0
        for (*_, v), idx in zip(self._blocks(np.ones(self.node.shape + (3,)), 0.0), self.keep):
            if np.ndim(v) == 0:
                np.add.at(static, at[first:first + idx.size], v)
            first += idx.size
        self.static = static.reshape(self.B.shape)
        # Row weights of the face terms: an owned node is the upper node of the face below
        # it (faces[:-1] along the axis) and the lower node of the face above (faces[1:]).
        inner = self.interior[core]
        self.face_weights = []
        for axis in range(self.dim):
            dx = self.grid.spacing[self.dim - 1 - axis]
            below, above = self._halves(self.open[axis], axis)
            self.face_weights.append(((inner & below) / dx, (inner & above) / dx))

    def _halves(self, faces, axis):
        """The face array's faces below and above each owned node along `axis`."""
        lo = [slice(None)] * self.dim
        hi = [slice(None)] * self.dim
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        return faces[tuple(lo)], faces[tuple(hi)]

    def block_values(self, gu, shift):
        """The 3 x 3 blocks of J at the ghosted state gu, in the pattern's CSR order."""
        B = self.B
        np.copyto(B, self.static)
        B[H, H, 0] += shift
        for axis, derivatives in enumerate(self._face_derivatives(gu)):
            down, up = 1 + 2 * axis, 2 + 2 * axis  # star points -1 and +1 along the axis
            w_below, w_above = self.face_weights[axis]
            (lo_b, lo_a), (hi_b, hi_a), (p_b, p_a) = (self._halves(d, axis)
                                                       for d in derivatives)
            B[H, H, 0] += w_below * hi_b - w_above * lo_a
            B[H, H, down] += w_below * lo_b
            B[H, H, up] -= w_above * hi_a
            B[H, P, 0] += w_below * p_b + w_above * p_a
            B[H, P, down] -= w_below * p_b
            B[H, P, up] -= w_above * p_a
        core = (slice(1, -1),) * self.dim
        vdw, spring, _ = self.problem.adhesion
        slope = adhesion_derivative(gu[core + (H,)], vdw, spring)
        if np.ndim(slope):  # a constant one (springs alone) is among the static entries
            B[P, H, 0] -= self.interior[core] * slope
        return np.ascontiguousarray(B.reshape(9, -1)[:, self.from_star].T)

    def values(self, gu, shift):
        """The COO values at the ghosted (padded) state gu, in the order of the pattern,
        written into one buffer whose tail holds the explicit zeros (overwritten by the
        next call)."""
        out = []
        for (_, rn, _, _, _, v), idx in zip(self._blocks(gu, shift), self.keep):
            if np.ndim(v) == 0:
                out.append(np.full(idx.size, v))
            else:
                out.append(np.broadcast_to(v, rn.shape).ravel()[idx])
        np.concatenate(out, out=self._values[:self._values.size - self.n_zeros])
        return self._values

    def assemble(self, U, shift, mat):
        """Write J(U) + shift dF/dUdot into `mat` (a matrix of this pattern)."""
        gu = self.grid.ghosted(U, self.local)
        if self.blocked:
            mat.setValuesBlockedCSR(self.csr_i, self.csr_j, self.block_values(gu, shift))
            mat.assemble()
        else:
            mat.setValuesCOO(self.values(gu, shift), addv=PETSc.InsertMode.INSERT_VALUES)

    def __call__(self, ts, t, U, Udot, shift, J, Pmat):
        """TS IJacobian callback. With a separate preconditioner matrix (-blister_pc_rebuild_its)
        J is assembled every time and copied into Pmat only after a linear solve that failed
        or took rebuild_its iterations more than the first solve after the last copy (an
        inexact PC such as ASM needs several from the start): PCSetUp rebuilds nothing while
        Pmat is unchanged.

        With `reuse` > 0, J is kept from the last Newton iteration when that iteration moved
        h by at most reuse max |h| while Newton contracted fast (NewtonTest.barely_moved),
        the shift is the same and the linear solve did not fail: the state barely changed,
        so J barely did, and Newton stays fast; NewtonTest's error estimate follows the
        contraction it measures."""
        ksp = ts.getSNES().getKSP()
        if (self.reuse and shift == self.shift and ksp.getConvergedReason() >= 0
                and self.newton.barely_moved(self.reuse)):
            return
        self.assemble(U, shift, J)
        self.assembled += 1
        self.shift = shift
        if J.handle == Pmat.handle:
            return
        its = ksp.getIterationNumber()
        if self.fresh_its is None and self.refreshed:
            self.fresh_its = its
        if (not self.refreshed or ksp.getConvergedReason() < 0
                or its >= self.fresh_its + self.rebuild_its):
            J.copy(Pmat, PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            Pmat.assemble()
            self.refreshed += 1
            self.fresh_its = None

    def conserve_mass(self, ksp, b, x):
        """KSP post-solve: give the h part of the solution x of J x = b the sum an exact
        solve gives, sum(b_h)/shift, by an even shift of the free (not pinned) nodes. The h
        rows are in conservation form, so J maps the sum of the h entries to shift times
        that sum, and an exact Newton update leaves the mass of the step's start; an
        inexact one (GMRES to rtol 1e-2 with an incomplete factor, or a factor kept from
        another shift) moves it by the sum of the linear residual over the h rows/shift
        (measured without this: 4e-8 over jobs/fig2.sh's noisy run, 1.3e-10 over its
        deterministic one on 2 ranks). The correction is that small, so Newton's convergence
        does not see it."""
        if self.shift is None:
            return
        bh = self.grid.owned(b)[..., H]
        xh = self.grid.owned(x, readonly=False)[..., H]
        defect = self.comm.allreduce(float(bh.sum()) / self.shift - float(xh.sum()))
        xh[self.free] += defect / self.n_free


def set_analytic_jacobian(ts, problem, rebuild_its=0, newton=None, reuse=0.0):
    """Give `ts` the analytic IJacobian (SNES then builds no coloring) and its linear solves
    the mass correction (`conserve_mass`); with rebuild_its > 0 the preconditioner gets its
    own matrix, refreshed after slow linear solves; with reuse > 0 the Jacobian is kept over
    Newton iterations that barely move h (`newton`: the SNES's NewtonTest)."""
    jac = AnalyticJacobian(problem, rebuild_its, newton, reuse)
    pmat = jac.matrix.duplicate() if rebuild_its else jac.matrix
    ts.setIJacobian(jac, jac.matrix, pmat)
    ts.getSNES().getKSP().setPostSolve(jac.conserve_mass)
    return jac
