"""The Metropolis-adjusted stochastic steps (-blister_noise_scheme metropolis and midpoint).

The semi-discrete SDE of the noisy film on the free nodes (all nodes when periodic, the
interior when pinned),

    dh = (-A(h) grad E(h) + kT div A(h)) dt + sqrt(2 kT) G^T diag(m_f/dV)^(1/2) dW_f,

with A = G^T diag(m_f) G / dV (G the face gradient, m_f the face mobility, W_f one Brownian
motion per face), kT = N^2/2 and E = dV sum(psi^2/2 + e_adhesion(h)), psi = lap h, leaves
exp(-E/kT) restricted to h > 0 invariant. Each step here is a Metropolis-Hastings move whose
stationary law is exactly that measure, at any dt (Bou-Rabee, Donev and Vanden-Eijnden
2014 take the same route with explicit proposals; ours is linearly implicit, for the
stiffness of lap^3):

- the move is y = h + G^T w, w the mass carried across each face, so mass is conserved
  exactly. With D = diag(m_f/dV) frozen at h and K = G L G^T (L the Hessian of the
  quadratic part of E), w solves

      (I + dt D K) w = dt phi + sqrt(2 kT dt D) xi + sqrt(kT) dt D Y^T zeta,

  phi the face drift (G^T phi is the drift above), xi the face normals of the Brownian
  path (noise.face_normals), zeta auxiliary normals and Y = S G^T with S^T S = L. The
  noise covariance kT dt (2 D + dt D K D) is the one that makes the frozen linear step
  leave the Gibbs Gaussian exactly invariant; every stiff mode is damped by 1/(1 + lam dt)
  and redrawn from its Gibbs variance (Crank-Nicolson's amplification tends to -1 there);
- acceptance is min(1, exp(-(E(y) - E(h))/kT) q_y(-w)/q_h(w)), q the Gaussian density of
  w (the reverse move uses the linearization at y). The map (h, w) -> (h + G^T w, -w) is
  an involution that keeps volume, so the move is exact on the extended space of (h, w)
  whether or not G^T is one to one (2D, periodic); a proposal with a node h <= 0 is
  rejected, so positivity costs no truncation or fading of the noise;
- every matrix is I + dt C or 2 I + dt C with C = Y D Y^T (Woodbury and Sylvester take
  the face matrices there), symmetric positive definite and bounded below by I whatever
  the range of m (h^3, from the film to the blister), and log det D is a sum of logs.
  S = sqrt(dV) lap (and sqrt(dV spring) I with springs) is sparse, so C is banded on a
  pinned grid and is factored by LAPACK's banded Cholesky (O(nodes bandwidth^2)); a
  periodic grid, where the wrap-around fills the band, takes dense Cholesky.

On a 1D pinned grid, Midpoint (below) replaces the frozen-mobility proposal by an
implicit-midpoint one, rejected far less often; the acceptance test is the same.

Members of a batch are independent: every array carries the batch as its leading axis,
and every operation acts on each member alone, so a member's numbers do not depend on the
batch it shares.
"""

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from . import midpoint1d
from .jacobian import mobility_derivatives
from .model import adhesion_pressure
from .noise import auxiliary_normals, face_normals, uniforms
from .options import InputError


def adhesion_energy(h, vdw, spring, spring_length):
    """e with de/dh = model.adhesion_pressure: -vdw/(6 h^2) + (spring/2)(h - l)^2."""
    e = 0.0
    if vdw:
        e = e - vdw / (6.0 * h ** 2)
    if spring:
        e = e + 0.5 * spring * (h - spring_length) ** 2
    return e


def _mul(M, x):
    """M x for a sparse M and a batch of vectors x (members, columns of M)."""
    return (M @ x.T).T


class Lattice:
    """Nodes, faces and the compact Laplacian of the whole grid, as sparse matrices.

    Nodes are numbered in natural order (x fastest). A face joins a node to its east (x)
    or north (y) neighbour; with the pinned boundary only faces between two free nodes
    carry flux, as in model.py.
    """

    def __init__(self, sizes, spacing, periodic):
        self.sizes, self.spacing, self.periodic = tuple(sizes), tuple(spacing), periodic
        self.dim = len(sizes)
        self.dV = float(np.prod(spacing))
        shape = tuple(reversed(self.sizes))  # numpy order (ny, nx)
        nodes = np.arange(int(np.prod(shape))).reshape(shape)
        free = np.ones(shape, bool)
        if not periodic:
            for axis in range(self.dim):
                idx = [slice(None)] * self.dim
                for side in (0, -1):
                    idx[axis] = side
                    free[tuple(idx)] = False
        self.shape, self.free = shape, free.ravel()
        index = np.full(nodes.size, -1)
        index[self.free] = np.arange(self.free.sum())
        self.n = n = int(self.free.sum())
        lo, hi, comp, dx, rows, cols, vals = [], [], [], [], [], [], []
        for axis in range(self.dim):  # numpy axis: 0 is y in 2D
            h = self.spacing[self.dim - 1 - axis]
            up = np.roll(nodes, -1, axis=axis)
            ok = np.ones(shape, bool)
            if not periodic:
                idx = [slice(None)] * self.dim
                idx[axis] = -1
                ok[tuple(idx)] = False
            a, b = nodes[ok], up[ok]
            rows += [a, b]
            cols += [b, a]
            vals.append(np.full(2 * a.size, 1.0 / h ** 2))
            keep = self.free[a] & self.free[b]
            lo.append(a[keep])
            hi.append(b[keep])
            comp.append(np.full(keep.sum(), 0 if axis == self.dim - 1 else 1))
            dx.append(np.full(keep.sum(), h))
        rows.append(nodes.ravel())
        cols.append(nodes.ravel())
        vals.append(np.full(nodes.size, -sum(2.0 / h ** 2 for h in self.spacing)))
        lap = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                            shape=(nodes.size, nodes.size))
        self.lo, self.hi = np.concatenate(lo), np.concatenate(hi)
        self.component, self.dx = np.concatenate(comp), np.concatenate(dx)
        self.lap_free = lap[self.free][:, self.free].tocsr()
        self.lap_fixed = lap[self.free][:, ~self.free].tocsr()
        self.lo_free, self.hi_free = index[self.lo], index[self.hi]
        faces = np.arange(self.lo.size)
        self.G = sp.csr_matrix((np.concatenate([-1.0 / self.dx, 1.0 / self.dx]),
                                (np.concatenate([faces, faces]),
                                 np.concatenate([self.lo_free, self.hi_free]))),
                               shape=(self.lo.size, n))
        self.GT = self.G.T.tocsr()
        self.R = self._circulations(nodes)

    def _circulations(self, nodes):
        """A basis R (faces x k) of the kernel of G^T, the face moves that move no mass:
        the circulation around each cell of four faces (one cell less when periodic, where
        they sum to zero) and, when periodic, a uniform flow along each axis. None when the
        kernel is empty (1D pinned)."""
        F, columns = self.lo.size, []
        face_of = np.full((self.dim, nodes.size), -1)  # face from a lower node, per axis
        face_of[self.component, self.lo] = np.arange(F)
        if self.dim == 2:
            east, north = (np.roll(nodes, -1, axis=a).ravel() for a in (1, 0))
            k = nodes.ravel()  # cell of lower-left node k: +x(k) +y(east) -x(north) -y(k)
            faces = np.stack([face_of[0, k], face_of[1, east[k]], face_of[0, north[k]],
                              face_of[1, k]])
            faces = faces[:, np.all(faces >= 0, axis=0)]
            if self.periodic:
                faces = faces[:, 1:]
            cells = np.broadcast_to(np.arange(faces.shape[1]), faces.shape)
            signs = np.broadcast_to(np.array([[1.0], [1.0], [-1.0], [-1.0]]), faces.shape)
            columns.append(sp.csr_matrix((signs.ravel(), (faces.ravel(), cells.ravel())),
                                         shape=(F, faces.shape[1])))
        if self.periodic:
            columns.append(sp.csr_matrix(np.eye(self.dim)[self.component]))
        if not columns:
            return None
        return (sp.diags(self.dx) @ sp.hstack(columns)).tocsr()  # G^T R = 0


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
        ab[:, :rows] = dt * _mul(self.map, d).reshape(members, rows, kd + 1)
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


class Metropolis:
    """The Metropolis step of a batch of members on a `Lattice` (arrays: (members, nodes)
    for heights, (members, faces) for face quantities)."""

    def __init__(self, lattice, params, h_fixed, dt):
        self.lat = lat = lattice
        self.dt = dt
        self.kT = 0.5 * params["N"] ** 2
        self.ito = params["ito_correction"]
        self.m, self.m_a, self.m_b = mobility_derivatives(params["mobility"])
        self.adhesion = (params["vdw"], params["spring"], params["spring_length"])
        self.seed = params["seed"]
        self.bvec = lat.lap_fixed @ h_fixed  # lap h on free nodes: lap_free h + bvec
        S = np.sqrt(lat.dV) * lat.lap_free  # S^T S = L, the Hessian of the quadratic E
        if params["spring"]:  # rows of lap and of the springs interleaved: a narrow band
            S = sp.vstack([S, np.sqrt(lat.dV * params["spring"]) * sp.eye(lat.n)]).tocsr()
            S = S[np.arange(2 * lat.n).reshape(2, -1).T.ravel()]
        self.Y = (S @ lat.G.T).tocsr()
        self.YT = self.Y.T.tocsr()
        self._factorizations()
        self._path = {}  # the Brownian bridge's shared ancestors (noise.face_normals)

    def _factorizations(self):
        """The Cholesky structures of the frozen-mobility proposal."""
        kind = DenseCholesky if self.lat.periodic else BandedCholesky
        self.cholesky = kind(self.Y)
        self.circulation, self.RT = None, None
        if self.lat.R is not None:
            self.RT = self.lat.R.T.tocsr()
            self.circulation = kind(self.RT)

    # ----- the model on the free nodes -----
    def energy(self, h):
        psi = _mul(self.lat.lap_free, h) + self.bvec
        e = 0.5 * np.sum(psi * psi, axis=-1)
        if any(self.adhesion[:2]):
            e = e + np.sum(adhesion_energy(h, *self.adhesion), axis=-1)
        return self.lat.dV * e

    def energy_gradient(self, h):
        """dE/dh = dV p (p = lap psi + p_adhesion, psi = 0 on the pinned boundary)."""
        lap = self.lat.lap_free  # symmetric on the free nodes
        p = _mul(lap, _mul(lap, h) + self.bvec)
        if any(self.adhesion[:2]):
            p = p + adhesion_pressure(h, *self.adhesion)
        return self.lat.dV * p

    def face_drift(self, h, m):
        """phi with drift = G^T phi: the face fluxes of -A grad E + kT div A for face
        mobilities m."""
        lat = self.lat
        q = m * _mul(lat.G, self.energy_gradient(h))
        if self.ito:
            a, b = h[:, lat.lo_free], h[:, lat.hi_free]
            q = q - self.kT * (self.m_b(a, b) - self.m_a(a, b)) / lat.dx
        return -q / lat.dV

    def drift(self, h, m):
        """-A grad E + kT div A on the free nodes, for face mobilities m."""
        return _mul(self.lat.GT, self.face_drift(h, m))

    def linearization(self, h):
        """What a move from h needs: face mobilities m, weights d = m/dV, the factors of
        I + dt C and 2 I + dt C, the face drift, the energy and the log determinant of the
        proposal's covariance (up to a constant)."""
        lat, dt = self.lat, self.dt
        m = self.m(h[:, lat.lo_free], h[:, lat.hi_free])
        d = m / lat.dV
        one, logdet_one = self.cholesky.factor(d, 1.0, dt)
        two, logdet_two = self.cholesky.factor(d, 2.0, dt)
        logdet = np.sum(np.log(d), axis=-1) + logdet_two - 2.0 * logdet_one
        lin = {"m": m, "d": d, "one": one, "two": two, "f": self.face_drift(h, m),
               "E": self.energy(h)}
        if self.circulation is not None:
            lin["circulation"], logdet_circ = self.circulation.factor(1.0 / d, 0.0, 1.0)
            logdet = logdet + logdet_circ
        lin["logdet"] = logdet
        return lin

    def _log_density(self, lin, w):
        """log q of the face move w from the state of `lin`, up to a constant: the
        residual r = (I + dt D K) w - dt phi is the noise, of covariance
        kT dt D^(1/2) (2 I + dt U^T U) D^(1/2), U = Y D^(1/2), and
        (2 I + dt U^T U)^(-1) = (I - dt U^T (2 I + dt C)^(-1) U)/2."""
        dt, d = self.dt, lin["d"]
        r = w + dt * d * _mul(self.YT, _mul(self.Y, w)) - dt * lin["f"]
        u = _mul(self.Y, r)
        quad = 0.5 * (np.sum(r * r / d, axis=-1) -
                      dt * np.sum(u * self.cholesky.solve(lin["two"], u), axis=-1))
        if self.circulation is not None:  # marginal over the moves w + R c of the same y
            b = _mul(self.RT, r / d)
            quad = quad - 0.5 * np.sum(b * self.circulation.solve(lin["circulation"], b), axis=-1)
        return -0.5 * quad / (self.kT * dt) - 0.5 * lin["logdet"]

    def propose(self, h, lin, xi, zeta):
        """The proposal y from h for face normals xi (members, faces) and auxiliary normals
        zeta (members, rows of Y); also its face move w. (I + dt D K)^(-1) b is
        b - dt D Y^T (I + dt C)^(-1) Y b."""
        dt, d = self.dt, lin["d"]
        b = dt * lin["f"] + np.sqrt(2.0 * self.kT * dt * d) * xi
        b = b + np.sqrt(self.kT) * dt * d * _mul(self.YT, zeta)
        w = b - dt * d * _mul(self.YT, self.cholesky.solve(lin["one"], _mul(self.Y, b)))
        return h + _mul(self.lat.GT, w), w

    def step(self, h, lin, xi, zeta, uniform):
        """One Metropolis step of every member: (new h, its linearization, accepted mask,
        positive-proposal mask)."""
        y, w = self.propose(h, lin, xi, zeta)
        positive = np.all(y > 0.0, axis=-1)
        trial = np.where(positive[:, None], y, h)
        new = self.linearization(trial)
        with np.errstate(over="ignore", invalid="ignore"):
            log_alpha = (-(new["E"] - lin["E"]) / self.kT + self._log_density(new, -w)
                         - self._log_density(lin, w))
        accept = positive & (np.log(uniform) < log_alpha)
        for value, old in zip(new.values(), lin.values()):
            value[~accept] = old[~accept]
        return np.where(accept[:, None], y, h), new, accept, positive

    # ----- the random input of a step -----
    def inputs(self, realizations, interval, level, position):
        """Face normals of the Brownian path, auxiliary normals and the acceptance uniform
        of sub-interval `position` of level `level` of noise interval `interval`, per
        member."""
        xi = face_normals(self.seed, realizations, interval, level, position, self.lat.lo,
                          self.lat.component, self._path)
        return (xi, self.auxiliary(realizations, interval, level, position),
                uniforms(self.seed, realizations, interval, level, position))

    def auxiliary(self, realizations, interval, level, position):
        """The auxiliary normals zeta of the proposal's O(dt) noise term (rows of Y)."""
        return auxiliary_normals(self.seed, realizations, interval, level, position,
                                 self.Y.shape[0])


class Midpoint(Metropolis):
    """The Metropolis step with the implicit-midpoint proposal (-blister_noise_scheme
    midpoint), on grids where G^T is one to one (1D, pinned).

    The frozen-mobility proposal of Metropolis is rejected at a rate that falls only as
    dt^0.4 (docs/noise.md): its Gaussian cannot follow the mobility that the stiff modes,
    redrawn at every step, change by about 10%. Here the face move w from h solves

        w = dt phi_s(hb) + sqrt(2 kT dt D(hb)) xi,   hb = (h + y)/2 = h + G^T w/2,

    with phi_s the face drift -D G grad E + kT S of the Ito drift's half S (Stratonovich
    form) and D = m(hb)/dV: an implicit midpoint step. xi_h(w) is explicit, and the move
    has the density q_h(w) = phi(xi_h(w)) |det d xi_h/dw| (G^T one to one: that of y). The
    reverse move from y is -w, with the same hb. Newton's method (a banded Jacobian of
    bandwidth 3 in 1D, analytic, banded LU; compiled in midpoint1d) finds w; the move is accepted only if
    Newton from y for the reverse noise returns to h, so the proposal is one to one on the
    moves it makes and the step stays exact whatever the map xi_h does at high stiffness.
    For a quadratic E, the energy and the drift cancel in the acceptance, and Crank-Nicolson
    keeps the stiff modes out of hb, so nearly every move is accepted.
    """

    NEWTON_STEPS = 30
    NEWTON_TOL = 1e-10  # Newton stops where |xi_base(w) - target| is below this
    RETURN_TOL = 1e-8  # the reverse solve must return -w to this fraction of max |w|

    def __init__(self, lattice, params, h_fixed, dt):
        if lattice.R is not None or lattice.dim != 1:
            raise InputError("-blister_noise_scheme midpoint: needs a grid where every face "
                             "move moves mass (1D, -blister_bc pinned); use metropolis")
        super().__init__(lattice, params, h_fixed, dt)
        self.model = midpoint1d.Model(lattice, params, h_fixed, dt)

    def _factorizations(self):
        """None: the midpoint proposal factors its own banded Jacobian (midpoint1d)."""

    def _constants(self):
        m = self.model
        return m.fixed, m.scalars, m.flags, m.band, self.NEWTON_STEPS, self.NEWTON_TOL

    def solve(self, base, target, w):
        """The move w with xi_base(w) = target, by Newton from w: (w, solved mask)."""
        w = np.array(w, dtype=float)
        solved = np.zeros(base.shape[0], bool)
        midpoint1d.solve(np.ascontiguousarray(base), np.ascontiguousarray(target), w,
                         *self._constants(), solved)
        return w, solved

    def log_acceptance(self, h, E_h, w):
        """log of the acceptance ratio of the moves w from h (energies E_h), -inf where the
        reverse solve does not return; also E(y)."""
        out, E_y = np.empty(h.shape[0]), np.zeros(h.shape[0])
        midpoint1d.log_ratios(np.ascontiguousarray(h), np.asarray(E_h, dtype=float),
                              np.ascontiguousarray(w), *self._constants(), self.RETURN_TOL,
                              out, E_y)
        return out, E_y

    def linearization(self, h):
        return {"E": self.energy(h)}

    def step(self, h, lin, xi, zeta, uniform):
        h, E = np.array(h, dtype=float), lin["E"].copy()
        accepted, positive = np.zeros(h.shape[0], bool), np.zeros(h.shape[0], bool)
        with np.errstate(divide="ignore"):
            log_u = np.log(uniform)
        midpoint1d.steps(h, E, np.ascontiguousarray(xi), log_u, *self._constants(),
                         self.RETURN_TOL, accepted, positive)
        return h, {"E": E}, accepted, positive

    def auxiliary(self, realizations, interval, level, position):
        """None: the midpoint proposal has no auxiliary noise."""
        return None
