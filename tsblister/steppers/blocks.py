"""The midpoint Metropolis step in blocks (-blister_block_size), on any lattice: 1D and 2D,
pinned and periodic.

A global Metropolis test accepts or rejects the whole film, so its acceptance falls as the
grid grows (docs/noise.md). Here the faces are cut into blocks and each block makes its own
implicit-midpoint move with the rest of the film fixed, accepted or rejected by its own test
against the Gibbs measure conditioned on the rest. Each such move leaves exp(-E/kT) on
h > 0 invariant (the map (h, w) -> (h + G^T w, -w) is an involution that keeps volume,
whether or not G^T is one to one on the block's faces), so every composition of them does,
and the acceptance depends on the block's size, not the grid's.

The blocks. The nodes are cut into patches of `size` nodes along each axis, shifted by an
offset drawn at every step; a block is the faces whose lower node lies in a patch (`size`
faces in 1D, about 2 size^2 in 2D). The patches are coloured by the parity of their index
along each axis (2 colours in 1D, 4 in 2D), and a step sweeps the colours in the
symmetric (Strang) order c0 c1 .. c(last) .. c1 c0: the last colour over the whole step, the
others over its two halves, with the face normals of the Brownian path over each half (its
bridge: the halves sum to the step's). So each face carries the path's increment over the
step, and the splitting is symmetric; its error in the dynamics is measured in docs/noise.md.

A block's move, on its nodes n_B (the faces' ends), with the rest of h fixed:

    hb = h_B + G_B^T w / 2,   xi_f(w) = u_f (w_f + dt D_f g_f - ito_f (dm/db - dm/da)),

D_f = m_f(hb)/dV, u_f = 1/sqrt(2 kT dt D_f), g = G dE/dh(hb) with
dE/dh(hb) = K_B hb + r_B + dV p_adhesion(hb) on n_B (K_B the block of dV lap^2, r_B what
the rest of the film adds), ito_f = dt kT/(2 dx_f dV) (half the Ito drift: the Stratonovich
form), as steppers.midpoint in 1D. Its Jacobian diag(u) (I + B G_B^T / 2) is dense (a block
has a few dozen faces); it is factored in node space, I + G_B^T B / 2 by a compiled LU (24
nodes against 32 faces for a 2D block of 4: a short 41^2 run takes 0.84 of the time of the
face-space LU), and Newton iterates on the factors of its first and third iterates (chord
iterations, refactored where they slow: 6 factorizations a move where plain Newton takes
10). The kernels are compiled with LLVM's reassociation (FAST).
"""

import copy

import numpy as np
from numba import njit

from ..jacobian import mobility_point, skew_point
from ..noise import block_draws, face_normals
from .metropolis import Metropolis
from .midpoint import fraction_to_boundary

ACCEPTED, REJECTED, NONPOSITIVE = 0, 1, 2
# LLVM may reassociate and contract (vectorized sums); no nnan or ninf: the tests of
# positivity and finiteness stay
FAST = {"reassoc", "contract", "nsz", "arcp"}


@njit(cache=True, fastmath=FAST)
def _residual(h_B, w, r_B, K, la, lb, dxf, s, flags, hb, eg, x, parts):
    """xi(w) of a block into x; False where hb <= 0. parts[f] keeps (u, D, g, r, m_a, m_b,
    ito) of face f for the Jacobian."""
    dV, dt, kT, vdw, spring, length = s[0], s[1], s[2], s[3], s[4], s[5]
    nn, nf = h_B.size, w.size
    hb[:] = h_B
    for f in range(nf):
        d = 0.5 * w[f] / dxf[f]
        hb[la[f]] -= d
        hb[lb[f]] += d
    for i in range(nn):
        if not hb[i] > 0.0:
            return False
    for i in range(nn):
        acc = r_B[i]
        for j in range(nn):
            acc += K[i, j] * hb[j]
        if vdw or spring:
            acc += dV * (vdw / (3.0 * hb[i] ** 3) + spring * (hb[i] - length))
        eg[i] = acc
    for f in range(nf):
        a, b = la[f], lb[f]
        m, m_a, m_b = mobility_point(hb[a], hb[b], flags[1])
        D = m / dV
        g = (eg[b] - eg[a]) / dxf[f]
        ito = 0.5 * dt * kT / (dxf[f] * dV) if flags[0] else 0.0
        r = w[f] + dt * D * g - ito * (m_b - m_a)
        u = 1.0 / np.sqrt(2.0 * kT * dt * D)
        x[f] = u * r
        parts[f, 0], parts[f, 1], parts[f, 2], parts[f, 3] = u, D, g, r
        parts[f, 4], parts[f, 5], parts[f, 6] = m_a, m_b, ito
    return True


@njit(cache=True, fastmath=FAST)
def _log_product(logdet, prod, x):
    """(logdet, prod) after multiplying x into the product whose log is logdet + log(prod):
    a log is taken only where prod leaves [1e-100, 1e100], not one a factor."""
    prod *= x
    if not 1e-100 < prod < 1e100:
        return logdet + np.log(prod), 1.0
    return logdet, prod


@njit(cache=True, fastmath=FAST)
def _jacobian(hb, K, la, lb, dxf, s, flags, parts, B, M, piv):
    """Factors of d xi/dw = U (I + B G_B^T / 2) of a block, U = diag(u), B = U^-1 d xi/d hb,
    in node space: M = I + G_B^T B / 2 (nodes x nodes, fewer than the faces in 2D) by LU
    into M and piv (det(I + B C) = det(I + C B)); log |det d xi/dw|, -inf if singular."""
    dV, dt, vdw, spring = s[0], s[1], s[3], s[4]
    nn, nf = hb.size, la.size
    B[:, :] = 0.0
    logdet, prod = 0.0, 1.0  # log prod u = logdet + log(prod)
    for f in range(nf):
        a, b = la[f], lb[f]
        u, D, g, r, m_a, m_b, ito = (parts[f, 0], parts[f, 1], parts[f, 2], parts[f, 3],
                                     parts[f, 4], parts[f, 5], parts[f, 6])
        logdet, prod = _log_product(logdet, prod, u)
        c = (dt * g - 0.5 * r / D) / dV
        B[f, a] += c * m_a
        B[f, b] += c * m_b
        if flags[0]:
            sa, sb = skew_point(hb[a], hb[b], flags[1])
            B[f, a] += ito * sa
            B[f, b] += ito * sb
        k = dt * D / dxf[f]
        for j in range(nn):
            B[f, j] += k * (K[b, j] - K[a, j])
        if vdw or spring:
            B[f, b] += k * dV * (spring - vdw / hb[b] ** 4)
            B[f, a] -= k * dV * (spring - vdw / hb[a] ** 4)
    M[:, :] = 0.0
    for i in range(nn):
        M[i, i] = 1.0
    for f in range(nf):
        a, b, q = la[f], lb[f], 0.5 / dxf[f]
        for j in range(nn):
            M[b, j] += q * B[f, j]
            M[a, j] -= q * B[f, j]
    return logdet + np.log(prod) + _lu(M, piv)


@njit(cache=True, fastmath=FAST)
def _solve(B, M, piv, la, lb, dxf, parts, r, z):
    """r <- (d xi/dw)^-1 r from _jacobian's factors (Woodbury:
    (I + B C)^-1 = I - B (I + C B)^-1 C, C = G_B^T / 2); z: node-space work."""
    nn, nf = z.size, r.size
    z[:] = 0.0
    for f in range(nf):
        r[f] /= parts[f, 0]
        q = 0.5 * r[f] / dxf[f]
        z[lb[f]] += q
        z[la[f]] -= q
    _lu_solve(M, piv, z)
    for f in range(nf):
        acc = 0.0
        for j in range(nn):
            acc += B[f, j] * z[j]
        r[f] -= acc


@njit(cache=True, fastmath=FAST)
def _lu(J, piv):
    """LU of J in place, partial pivoting (whole rows swapped): log |det J|, -inf if
    singular. The rows below the pivot are updated in pairs (the pivot row read once for
    two), those with a zero multiplier skipped, and the pivots multiplied, their log taken
    only where the product leaves [1e-100, 1e100]: at 24 x 24, 0.88 of the time of a row
    at a time and a log a pivot."""
    n = J.shape[0]
    logdet, prod = 0.0, 1.0
    for k in range(n):
        p, big = k, abs(J[k, k])
        for i in range(k + 1, n):
            if abs(J[i, k]) > big:
                p, big = i, abs(J[i, k])
        piv[k] = p
        if not big > 0.0:
            return -np.inf
        if p != k:
            for j in range(n):
                J[k, j], J[p, j] = J[p, j], J[k, j]
        logdet, prod = _log_product(logdet, prod, big)
        inverse = 1.0 / J[k, k]
        top, held = J[k], -1
        for i in range(k + 1, n):
            if J[i, k] == 0.0:
                continue
            J[i, k] *= inverse
            if held < 0:
                held = i
                continue
            l0, l1, r0, r1 = J[held, k], J[i, k], J[held], J[i]
            for j in range(k + 1, n):
                r0[j] -= l0 * top[j]
                r1[j] -= l1 * top[j]
            held = -1
        if held >= 0:
            l0, r0 = J[held, k], J[held]
            for j in range(k + 1, n):
                r0[j] -= l0 * top[j]
    return logdet + np.log(prod)


@njit(cache=True, fastmath=FAST)
def _lu_solve(LU, piv, b):
    """b <- J^-1 b from _lu's factors, both substitutions along the rows (contiguous)."""
    n = LU.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for i in range(1, n):
        t, row = b[i], LU[i]
        for k in range(i):
            t -= row[k] * b[k]
        b[i] = t
    for k in range(n - 1, -1, -1):
        t, row = b[k], LU[k]
        for j in range(k + 1, n):
            t -= row[j] * b[j]
        b[k] = t / row[k]


@njit(cache=True, fastmath=FAST)
def _newton(h_B, r_B, target, w, K, la, lb, dxf, s, flags, steps, tol, hb, eg, x, parts,
            B, M, piv, fall, step):
    """The move w with xi(w) = target from w (in place), solved or not: chord iterations on
    the Jacobian of the first iterate, refactored at the third (two chord steps land near
    the root, whose Jacobian then serves the rest: 6 residuals a solve at 81^2, against
    9.5 on the first's factors alone) and wherever the largest residual falls by less
    than half; a step that would take a node of hb below a tenth of its value is
    shortened to stop there. One deterministic function of (h_B, target, the start), as
    the exactness check needs. x, parts and hb are left at the final w; fall and step
    are work."""
    nn, nf = h_B.size, w.size
    last = -1.0  # no factors yet
    for it in range(steps):
        if not _residual(h_B, w, r_B, K, la, lb, dxf, s, flags, hb, eg, x, parts):
            return False
        worst = 0.0
        for f in range(nf):
            worst = max(worst, abs(x[f] - target[f]))
        if worst <= tol:
            return True
        if it == 2 or not worst <= 0.5 * last:  # the first, the third, slow or not finite
            if not np.isfinite(_jacobian(hb, K, la, lb, dxf, s, flags, parts, B, M, piv)):
                return False
        last = worst
        for f in range(nf):
            step[f] = x[f] - target[f]
        _solve(B, M, piv, la, lb, dxf, parts, step, fall)
        fall[:] = 0.0
        for f in range(nf):
            d = 0.5 * step[f] / dxf[f]
            fall[la[f]] -= d
            fall[lb[f]] += d
        room = fraction_to_boundary(hb, fall)
        for f in range(nf):
            if not np.isfinite(step[f]):
                return False
            w[f] -= room * step[f]
    return False


@njit(cache=True, fastmath=FAST)
def _adhesion_energy(h, s):
    vdw, spring, length = s[3], s[4], s[5]
    return -vdw / (6.0 * h * h) + 0.5 * spring * (h - length) ** 2


@njit(cache=True, fastmath=FAST)
def workspace(nodes, faces):
    """The work arrays of a block move of up to `nodes` nodes and `faces` faces."""
    return (np.empty(6 * nodes + 12 * faces + nodes * faces + nodes * nodes),
            np.empty(nodes, np.int64))


@njit(cache=True, fastmath=FAST)
def block_move(h, target, log_u, nodes, la, lb, dxf, K, rows, L_ptr, L_idx, L_val, Q_ptr,
               Q_idx, Q_val, bvec, c, L_rows, s, flags, steps, tol, return_tol, w):
    """One Metropolis move of a block of a member's film h (free nodes; in place if
    accepted) for the face normals `target`: (ACCEPTED, REJECTED or NONPOSITIVE (Newton
    failed or y <= 0), the log acceptance ratio); w: the block's face moves (out).

    The block: its nodes, each face's ends la, lb in them and spacing dxf, K = dV lap^2 on
    its nodes, `rows` the nodes whose psi it changes and L_rows = lap there on its nodes;
    of the whole film: lap (L_*) and dV lap^2 (Q_*) as CSR, bvec and c = dV lap bvec."""
    work, piv = workspace(nodes.size, la.size)
    return _move(h, target, log_u, nodes, la, lb, dxf, K, rows, L_ptr, L_idx, L_val, Q_ptr,
                 Q_idx, Q_val, bvec, c, L_rows, s, flags, steps, tol, return_tol, w, work, piv)


@njit(cache=True, fastmath=FAST)
def _move(h, target, log_u, nodes, la, lb, dxf, K, rows, L_ptr, L_idx, L_val, Q_ptr,
          Q_idx, Q_val, bvec, c, L_rows, s, flags, steps, tol, return_tol, w, work, piv):
    """block_move in the work arrays of `workspace` (a step's moves share them)."""
    nn, nf = nodes.size, la.size
    dV, kT = s[0], s[2]
    h_B, r_B, hb = work[:nn], work[nn:2 * nn], work[2 * nn:3 * nn]
    eg, fall, y_B = work[3 * nn:4 * nn], work[4 * nn:5 * nn], work[5 * nn:6 * nn]
    at = 6 * nn
    x_f, x_r, target_r = work[at:at + nf], work[at + nf:at + 2 * nf], work[at + 2 * nf:at + 3 * nf]
    back, step = work[at + 3 * nf:at + 4 * nf], work[at + 4 * nf:at + 5 * nf]
    at += 5 * nf
    parts = work[at:at + 7 * nf].reshape(nf, 7)
    at += 7 * nf
    B = work[at:at + nf * nn].reshape(nf, nn)
    at += nf * nn
    M = work[at:at + nn * nn].reshape(nn, nn)
    piv = piv[:nn]
    for i in range(nn):
        h_B[i] = h[nodes[i]]
    for i in range(nn):  # r_B = dE/dh(h)_B - K h_B, the rest of the film's part
        acc = c[nodes[i]]
        for k in range(Q_ptr[nodes[i]], Q_ptr[nodes[i] + 1]):
            acc += Q_val[k] * h[Q_idx[k]]
        for j in range(nn):
            acc -= K[i, j] * h_B[j]
        r_B[i] = acc
    w[:] = 0.0
    if not _newton(h_B, r_B, target, w, K, la, lb, dxf, s, flags, steps, tol, hb, eg, x_f,
                   parts, B, M, piv, fall, step):
        return NONPOSITIVE, -np.inf
    y_B[:] = h_B
    for f in range(nf):
        y_B[la[f]] -= w[f] / dxf[f]
        y_B[lb[f]] += w[f] / dxf[f]
    for i in range(nn):
        if not y_B[i] > 0.0:
            return NONPOSITIVE, -np.inf
    logdet_f = _jacobian(hb, K, la, lb, dxf, s, flags, parts, B, M, piv)
    for f in range(nf):
        back[f] = -w[f]
    if not np.isfinite(logdet_f) or not _residual(y_B, back, r_B, K, la, lb, dxf, s, flags,
                                                  hb, eg, x_r, parts):
        return REJECTED, -np.inf
    logdet_r = _jacobian(hb, K, la, lb, dxf, s, flags, parts, B, M, piv)
    if not np.isfinite(logdet_r):
        return REJECTED, -np.inf
    quad = 0.0
    for f in range(nf):
        quad += x_f[f] * x_f[f] - x_r[f] * x_r[f]
    target_r[:] = x_r
    back[:] = 0.0
    if not _newton(y_B, r_B, target_r, back, K, la, lb, dxf, s, flags, steps, tol, hb, eg,
                   x_r, parts, B, M, piv, fall, step):
        return REJECTED, -np.inf
    size, miss = 0.0, 0.0
    for f in range(nf):
        size = max(size, abs(w[f]))
        miss = max(miss, abs(back[f] + w[f]))
    if not miss <= return_tol * size:
        return REJECTED, -np.inf
    dE = 0.0
    for i in range(rows.size):  # psi = lap h + bvec changes on `rows` only
        psi = bvec[rows[i]]
        for k in range(L_ptr[rows[i]], L_ptr[rows[i] + 1]):
            psi += L_val[k] * h[L_idx[k]]
        change = 0.0
        for j in range(nn):
            change += L_rows[i, j] * (y_B[j] - h_B[j])
        dE += 0.5 * ((psi + change) ** 2 - psi * psi)
    if s[3] or s[4]:
        for i in range(nn):
            dE += _adhesion_energy(y_B[i], s) - _adhesion_energy(h_B[i], s)
    log_alpha = -dV * dE / kT + 0.5 * quad + logdet_r - logdet_f
    if not log_u < log_alpha:
        return REJECTED, log_alpha
    for i in range(nn):
        h[nodes[i]] = y_B[i]
    return ACCEPTED, log_alpha


@njit(cache=True, fastmath=FAST)
def member_step(h, noise, log_u, sweep_colour, sweep_noise, colour_ptr, face_ptr, faces, la,
                lb, dxf, node_ptr, nodes, K_ptr, K, row_ptr, rows, LR_ptr, L_rows, L_ptr,
                L_idx, L_val, Q_ptr, Q_idx, Q_val, bvec, c, s_whole, s_half, flags, steps,
                tol, return_tol, tally):
    """One step of a member's film h (in place): the sweeps over the colours of a packed
    partition (Blocks.partition), each block's move by block_move with the face normals
    noise[sweep_noise] (0 and 2 the step's halves, 1 the whole), the step's j-th move
    testing log_u[j]; tally += (moves, rejected, nonpositive)."""
    most_nodes, most_faces = 0, 0
    for blk in range(face_ptr.size - 1):
        most_nodes = max(most_nodes, node_ptr[blk + 1] - node_ptr[blk])
        most_faces = max(most_faces, face_ptr[blk + 1] - face_ptr[blk])
    work, piv = workspace(most_nodes, most_faces)
    target, w = np.empty(most_faces), np.empty(most_faces)
    j = 0
    for sweep in range(sweep_colour.size):
        which = sweep_noise[sweep]
        s = s_whole if which == 1 else s_half
        colour = sweep_colour[sweep]
        for blk in range(colour_ptr[colour], colour_ptr[colour + 1]):
            f0, f1 = face_ptr[blk], face_ptr[blk + 1]
            n0, n1 = node_ptr[blk], node_ptr[blk + 1]
            r0, r1 = row_ptr[blk], row_ptr[blk + 1]
            for f in range(f0, f1):
                target[f - f0] = noise[which, faces[f]]
            outcome, _ = _move(
                h, target[:f1 - f0], log_u[j], nodes[n0:n1], la[f0:f1], lb[f0:f1], dxf[f0:f1],
                K[K_ptr[blk]:K_ptr[blk + 1]].reshape(n1 - n0, n1 - n0), rows[r0:r1], L_ptr,
                L_idx, L_val, Q_ptr, Q_idx, Q_val, bvec, c,
                L_rows[LR_ptr[blk]:LR_ptr[blk + 1]].reshape(r1 - r0, n1 - n0), s, flags,
                steps, tol, return_tol, w[:f1 - f0], work, piv)
            j += 1
            tally[0] += 1
            if outcome != ACCEPTED:
                tally[1] += 1
            if outcome == NONPOSITIVE:
                tally[2] += 1


class Block:
    """One block of a partition, packed for block_move."""

    def __init__(self, lattice, faces, L, Q):
        self.faces = faces
        ends = np.concatenate([lattice.lo_free[faces], lattice.hi_free[faces]])
        self.nodes = np.unique(ends)
        self.la = np.searchsorted(self.nodes, lattice.lo_free[faces])
        self.lb = np.searchsorted(self.nodes, lattice.hi_free[faces])
        self.dxf = lattice.dx[faces].astype(float)
        self.K = Q[self.nodes][:, self.nodes].toarray()
        self.rows = np.unique(L[self.nodes].indices)
        self.L_rows = L[self.rows][:, self.nodes].toarray()


class Blocks:
    """The partitions of a lattice's faces into blocks (one per offset, built when first
    drawn) and the film-wide operators of block_move."""

    def __init__(self, lattice, size, bvec):
        self.lat, self.size = lattice, size
        self.L = lattice.lap_free.tocsr()
        self.L.sort_indices()
        self.Q = (lattice.dV * (self.L @ self.L)).tocsr()
        self.Q.sort_indices()
        self.bvec = np.asarray(bvec, dtype=float)
        self.c = lattice.dV * (self.L @ self.bvec)
        shape = lattice.shape  # numpy order: (ny, nx) in 2D
        coords = np.unravel_index(np.flatnonzero(lattice.free), shape)
        self.lower = np.array([c[lattice.lo_free] for c in coords])  # per numpy axis
        self.colours = 2 ** lattice.dim
        # patches of any offset, at most; a step moves each block once or twice
        self.most = int(np.prod([-(-n // size) + 1 for n in shape]))
        self._cache = {}

    def offsets(self, word):
        """Per-axis offsets (numpy order) of the patches, from one random word."""
        return tuple(int(word // self.size ** a) % self.size for a in range(self.lat.dim))

    def groups(self, offset):
        """The Blocks of the patches shifted by `offset` (per numpy axis), by colour."""
        patch = [(self.lower[a] - offset[a]) // self.size for a in range(self.lat.dim)]
        colour = sum((p % 2) << a for a, p in enumerate(patch))
        key = np.zeros(self.lower.shape[1], dtype=np.int64)
        for p in patch:
            key = key * (p.max() + 2) + (p + 1)
        groups = []
        for c in range(self.colours):
            faces = np.flatnonzero(colour == c)
            groups.append([Block(self.lat, faces[key[faces] == k], self.L, self.Q)
                           for k in np.unique(key[faces])])
        return groups

    def partition(self, offset):
        """The blocks of `offset`, packed for member_step (built when first drawn, then
        kept: at most size^dim partitions)."""
        if offset not in self._cache:
            self._cache[offset] = self._pack(self.groups(offset))
        return self._cache[offset]

    @staticmethod
    def _pack(groups):
        """The blocks of a partition as flat arrays with pointers (member_step's
        colour_ptr .. L_rows), colour by colour."""
        blocks = [b for group in groups for b in group]

        def ptr(sizes):
            return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

        def cat(parts, dtype):
            return np.concatenate([np.ravel(p) for p in parts]).astype(dtype)

        return (ptr([len(g) for g in groups]), ptr([b.faces.size for b in blocks]),
                cat([b.faces for b in blocks], np.int64), cat([b.la for b in blocks], np.int64),
                cat([b.lb for b in blocks], np.int64), cat([b.dxf for b in blocks], float),
                ptr([b.nodes.size for b in blocks]), cat([b.nodes for b in blocks], np.int64),
                ptr([b.K.size for b in blocks]), cat([b.K for b in blocks], float),
                ptr([b.rows.size for b in blocks]), cat([b.rows for b in blocks], np.int64),
                ptr([b.L_rows.size for b in blocks]), cat([b.L_rows for b in blocks], float))

    def sweeps(self):
        """(colour, which noise: 0 and 2 the halves, 1 the whole step) in Strang order."""
        last = self.colours - 1
        return ([(c, 0) for c in range(last)] + [(last, 1)] +
                [(c, 2) for c in reversed(range(last))])


class BlockMidpoint(Metropolis):
    """The midpoint Metropolis step in blocks (-blister_block_size > 0): see the module."""

    NEWTON_STEPS = 60
    NEWTON_TOL = 1e-10
    RETURN_TOL = 1e-8

    def __init__(self, lattice, params, h_fixed, dt):
        super().__init__(lattice, params, h_fixed, dt)
        self.blocks = Blocks(lattice, params["block_size"], self.bvec)
        self.scalars = self._scalars(dt)
        self.flags = np.array([bool(params["ito_correction"]), params["mobility"] == "entropy"])
        self.sweeps = tuple(np.array(v, dtype=np.int64) for v in zip(*self.blocks.sweeps()))
        self.words = np.zeros(0, np.int64)

    def _scalars(self, dt):
        """member_step's scalars over the whole step and over its halves."""
        p = self.params
        s = np.array([self.lat.dV, dt, self.kT, p["vdw"], p["spring"], p["spring_length"]])
        half = s.copy()
        half[1] = 0.5 * dt
        return s, half

    def with_dt(self, dt):
        """The same scheme with step dt, sharing the blocks (their partitions are built once)."""
        other = copy.copy(self)
        other.dt, other.scalars, other._path = dt, self._scalars(dt), {}
        return other

    def _factorizations(self):
        """None: each block factors its own dense Jacobian."""

    def inputs(self, realizations, interval, level, position):
        """The path's face normals over the step and over its two halves, and per member
        the blocks' uniforms and the word that draws the patches' offset."""
        xi = face_normals(self.seed, realizations, interval, level, position, self.lat.lo,
                          self.lat.component, self._path)
        halves = np.array([face_normals(self.seed, realizations, interval, level + 1,
                                        2 * position + half, self.lat.lo, self.lat.component,
                                        self._path) for half in (0, 1)])
        u, words = block_draws(self.seed, realizations, interval, level, position,
                               2 * self.blocks.most, 2 ** 31)
        self.words = words
        return xi, halves, u

    def linearization(self, h):
        """Nothing: a block's move needs only the film."""
        return {}

    def step(self, h, lin, xi, zeta, uniform):
        """One step of every member: (new h, {}, tally of moves, rejected, nonpositive)."""
        h = np.array(h, dtype=float)
        tally = np.zeros((h.shape[0], 3), np.int64)
        b, L, Q = self.blocks, self.blocks.L, self.blocks.Q
        noise = np.ascontiguousarray(np.stack([zeta[0], xi, zeta[1]], axis=1))
        with np.errstate(divide="ignore"):
            log_u = np.log(uniform)
        for k in range(h.shape[0]):
            member_step(h[k], noise[k], log_u[k], *self.sweeps,
                        *b.partition(b.offsets(self.words[k])), L.indptr,
                        L.indices, L.data, Q.indptr, Q.indices, Q.data, b.bvec, b.c,
                        *self.scalars, self.flags, self.NEWTON_STEPS, self.NEWTON_TOL,
                        self.RETURN_TOL, tally[k])
        return h, lin, tally.T.copy()
