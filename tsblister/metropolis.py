"""The Metropolis-adjusted stochastic step (-blister_noise_scheme metropolis, the default).

The semi-discrete SDE of the noisy film, on the free nodes (all nodes when periodic, the
interior when pinned) and on the plane of fixed mass,

    dh = (-A(h) grad E(h) + kT div A(h)) dt + sqrt(2 kT) A(h)^(1/2) dW,   kT = N^2/2,

with A = G^T diag(m_f) G / dV (G the face gradient, m_f the face mobility) and
E = dV sum(psi^2/2 + e_adhesion(h)), psi = lap h, leaves exp(-E/kT) restricted to h > 0
invariant. Each step here is a Metropolis-Hastings move whose stationary law is exactly that
measure, at any dt (Bou-Rabee, Donev and Vanden-Eijnden 2014 take the same route with
explicit proposals; ours is implicit, for the stiffness of lap^3):

- proposal: the exact step of the linearization about the current state h with the mobility
  frozen, dz/dt = f(h) - A(h) L z plus its noise, with L the Hessian of the quadratic part
  of E. In the coordinates u = V^T L^(1/2) z, where L^(1/2) A L^(1/2) = V diag(lam) V^T,
  every mode is an independent Ornstein-Uhlenbeck step:
      u = (1 - e^(-lam dt))/lam * f_u + sqrt(kT (1 - e^(-2 lam dt))) * xi_u,
  stiff modes (lam dt >> 1) are drawn afresh from their Gibbs variance, none is left
  undamped (Crank-Nicolson's amplification tends to -1 there);
- noise: xi_u = lam^(-1/2) V^T L^(1/2) G^T (sqrt(m_f) xi_f)/sqrt(dV) from the face normals
  xi_f of the Brownian path (noise.face_normals), so for small dt the proposal is the face
  noise N sqrt(dt/dV) div(sqrt(m_f) xi_f) of the other schemes, and the noise of a step is
  one function of (seed, realization, interval, level);
- acceptance: min(1, exp(-(E(y) - E(h))/kT) q(y -> h)/q(h -> y)) with q the Gaussian
  proposal density (the reverse move uses the linearization at y). A proposal with a node
  h <= 0 is rejected: positivity costs no truncation or fading of the noise, and the
  rejections are counted per member.

Mass is conserved exactly: the move lies in the range of G^T. Members of a batch are
independent; every array carries the batch as its leading axis and the linear algebra
(one symmetric eigendecomposition per member and step) is batched by numpy. The matrices
are dense in the free nodes: 1D grids and small 2D grids.
"""

import numpy as np

from .jacobian import mobility_derivatives
from .model import adhesion_pressure
from .noise import auxiliary_normals, face_normals, uniforms


def adhesion_energy(h, vdw, spring, spring_length):
    """e with de/dh = model.adhesion_pressure: -vdw/(6 h^2) + (spring/2)(h - l)^2."""
    e = 0.0
    if vdw:
        e = e - vdw / (6.0 * h ** 2)
    if spring:
        e = e + 0.5 * spring * (h - spring_length) ** 2
    return e


def _apply(V, x):
    """V x for a batch of matrices and vectors."""
    return (V @ x[..., None])[..., 0]


def _logdet_spd(M):
    """log det of a batch of symmetric positive definite matrices (Cholesky)."""
    return 2.0 * np.sum(np.log(np.diagonal(np.linalg.cholesky(M), axis1=1, axis2=2)), axis=-1)


def _rows(x, M):
    """x M for a batch of rows x: one vector-matrix product per member, so that a member's
    numbers do not depend on how many others share its batch (a single (members x k) product
    takes other BLAS paths, and rounding, for other row counts; a rounding difference can
    flip a Metropolis decision)."""
    return (x[:, None, :] @ M)[:, 0, :]


class Lattice:
    """Nodes, faces and the compact Laplacian of the whole grid, as dense numpy matrices.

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
        n = int(self.free.sum())
        lo, hi, comp, dx = [], [], [], []
        lap = np.zeros((nodes.size, nodes.size))
        for axis in range(self.dim):  # numpy axis: 0 is y in 2D
            h = self.spacing[self.dim - 1 - axis]
            up = np.roll(nodes, -1, axis=axis)
            ok = np.ones(shape, bool)
            if not periodic:
                idx = [slice(None)] * self.dim
                idx[axis] = -1
                ok[tuple(idx)] = False
            a, b = nodes[ok], up[ok]
            np.add.at(lap, (a, b), 1.0 / h ** 2)
            np.add.at(lap, (b, a), 1.0 / h ** 2)
            keep = self.free[a] & self.free[b]
            lo.append(a[keep])
            hi.append(b[keep])
            comp.append(np.full(keep.sum(), 0 if axis == self.dim - 1 else 1))
            dx.append(np.full(keep.sum(), h))
        lap[np.diag_indices(nodes.size)] = -sum(2.0 / h ** 2 for h in self.spacing)
        self.lo, self.hi = np.concatenate(lo), np.concatenate(hi)
        self.component, self.dx = np.concatenate(comp), np.concatenate(dx)
        self.n = n
        self.lap_free = lap[np.ix_(self.free, self.free)]
        self.lap_fixed = lap[np.ix_(self.free, ~self.free)]
        G = np.zeros((self.lo.size, n))
        f = np.arange(self.lo.size)
        G[f, index[self.lo]] = -1.0 / self.dx
        G[f, index[self.hi]] = 1.0 / self.dx
        self.G = G
        self.lo_free, self.hi_free = index[self.lo], index[self.hi]


class Metropolis:
    """The Metropolis step of a batch of members on a `Lattice` (arrays: (members, nodes))."""

    def __init__(self, lattice, params, h_fixed, dt):
        self.lat = lat = lattice
        self.dt = dt
        self.kT = 0.5 * params["N"] ** 2
        self.ito = params["ito_correction"]
        self.m, self.m_a, self.m_b = mobility_derivatives(params["mobility"])
        self.adhesion = (params["vdw"], params["spring"], params["spring_length"])
        self.seed = params["seed"]
        self.bvec = lat.lap_fixed @ h_fixed  # lap h on free nodes: lap_free h + bvec
        # The plane of fixed mass: an orthonormal basis P orthogonal to the constants.
        ones = np.ones((lat.n, 1))
        q, _ = np.linalg.qr(np.hstack([ones, np.eye(lat.n)[:, :-1]]))
        P = q[:, 1:]
        hessian = lat.dV * lat.lap_free.T @ lat.lap_free
        if params["spring"]:
            hessian = hessian + lat.dV * params["spring"] * np.eye(lat.n)
        w, v = np.linalg.eigh(P.T @ hessian @ P)
        self.W = (v * np.sqrt(w)) @ v.T @ P.T  # L^(1/2) P^T: free nodes -> weighted plane
        self.W_inv = P @ (v / np.sqrt(w)) @ v.T  # its inverse on the plane
        self.Y = self.W @ lat.G.T  # (plane, faces)

    # ----- the model on the free nodes -----
    def energy(self, h):
        psi = _rows(h, self.lat.lap_free.T) + self.bvec
        e = 0.5 * np.sum(psi * psi, axis=-1)
        if any(self.adhesion[:2]):
            e = e + np.sum(adhesion_energy(h, *self.adhesion), axis=-1)
        return self.lat.dV * e

    def energy_gradient(self, h):
        """dE/dh = dV p (p = lap psi + p_adhesion, psi = 0 on the pinned boundary)."""
        psi = _rows(h, self.lat.lap_free.T) + self.bvec
        p = _rows(psi, self.lat.lap_free)  # lap is symmetric on the free nodes
        if any(self.adhesion[:2]):
            p = p + adhesion_pressure(h, *self.adhesion)
        return self.lat.dV * p

    def face_drift(self, h, m):
        """phi with drift = G^T phi: the face fluxes of -A grad E + kT div A for face
        mobilities m."""
        lat = self.lat
        a, b = h[:, lat.lo_free], h[:, lat.hi_free]
        q = m * _rows(self.energy_gradient(h), lat.G.T)
        if self.ito:
            q = q - self.kT * (self.m_b(a, b) - self.m_a(a, b)) / lat.dx
        return -q / lat.dV

    def drift(self, h, m):
        """-A grad E + kT div A on the free nodes, for face mobilities m."""
        return _rows(self.face_drift(h, m), self.lat.G)

    def linearization(self, h):
        """What a move from h needs: the face mobility m, C = L^(1/2) A L^(1/2) = B B^T
        with B = L^(1/2) G^T diag(m/dV)^(1/2), the inverses of C, I + dt C and 2 I + dt C,
        the log determinant of the proposal's covariance, the drift in weighted coordinates
        and the energy.

        C spans the range of m (h^3 from the film to the blister) times that of lap^3: its
        own Cholesky factor fails in double precision on an eps film, the triangular factor
        R of B^T = Q R (condition number its square root) does not: C^(-1) = R^(-1) R^(-T).
        """
        lat, dt = self.lat, self.dt
        m = self.m(h[:, lat.lo_free], h[:, lat.hi_free])
        B = self.Y * np.sqrt(m / lat.dV)[:, None, :]
        R = np.linalg.qr(np.swapaxes(B, 1, 2), mode="r")
        R_inv = np.linalg.inv(R)
        C = B @ np.swapaxes(B, 1, 2)
        eye = np.eye(C.shape[-1])
        one, two = eye + dt * C, 2.0 * eye + dt * C
        logdet = 2.0 * np.sum(np.log(np.abs(np.diagonal(R, axis1=1, axis2=2))), axis=-1)
        logdet = logdet + _logdet_spd(two) - 2.0 * _logdet_spd(one)
        return {"m": m, "C": C, "one_inv": np.linalg.inv(one),
                "gram": R_inv @ np.swapaxes(R_inv, 1, 2) @ np.linalg.inv(two),
                "f": _rows(self.drift(h, m), self.W.T), "E": self.energy(h), "logdet": logdet}

    def _log_density(self, lin, v):
        """log q of the weighted move v from the state of `lin`, up to a constant:
        v = (I + dt C)^(-1) (dt f + noise), noise ~ N(0, kT dt C (2 I + dt C))."""
        dt = self.dt
        r = v + dt * _apply(lin["C"], v) - dt * lin["f"]
        return -0.5 * np.sum(r * _apply(lin["gram"], r), axis=-1) / (self.kT * dt) - \
            0.5 * lin["logdet"]

    def propose(self, h, lin, xi, zeta):
        """The proposal y from h for face normals xi (members, faces) and plane normals
        zeta (members, nodes - 1); also its weighted move v = L^(1/2) (y - h).

        The noise sqrt(2 kT dt) L^(1/2) G^T sqrt(m/dV) xi + sqrt(kT) dt C zeta has the
        covariance kT dt (2 C + dt C^2) that makes the frozen linear step leave the Gibbs
        Gaussian exactly invariant; the second term is O(dt), the first the face noise.
        """
        dt, C = self.dt, lin["C"]
        noise = np.sqrt(2.0 * self.kT * dt) * _rows(np.sqrt(lin["m"] / self.lat.dV) * xi, self.Y.T)
        noise = noise + np.sqrt(self.kT) * dt * _apply(C, zeta)
        v = _apply(lin["one_inv"], dt * lin["f"] + noise)
        return h + _rows(v, self.W_inv.T), v

    def step(self, h, lin, xi, zeta, uniform):
        """One Metropolis step of every member: (new h, its linearization, accepted mask,
        positive-proposal mask)."""
        y, v = self.propose(h, lin, xi, zeta)
        positive = np.all(y > 0.0, axis=-1)
        trial = np.where(positive[:, None], y, h)
        new = self.linearization(trial)
        with np.errstate(over="ignore", invalid="ignore"):
            log_alpha = (-(new["E"] - lin["E"]) / self.kT + self._log_density(new, -v)
                         - self._log_density(lin, v))
        accept = positive & (np.log(uniform) < log_alpha)
        h = np.where(accept[:, None], y, h)
        kept = {}
        for key, value in lin.items():
            mask = accept.reshape((-1,) + (1,) * (value.ndim - 1))
            kept[key] = np.where(mask, new[key], value)
        return h, kept, accept, positive

    # ----- the random input of a step -----
    def inputs(self, realizations, interval, level, position):
        """Face normals of the Brownian path, plane normals and the acceptance uniform of
        sub-interval `position` of level `level` of noise interval `interval`, per member."""
        lat = self.lat
        xi = face_normals(self.seed, realizations, interval, level, position, lat.lo,
                          lat.component)
        zeta = auxiliary_normals(self.seed, realizations, interval, level, position,
                                 lat.n - 1)
        return xi, zeta, uniforms(self.seed, realizations, interval, level, position)


class FaceMetropolis(Metropolis):
    """The same Metropolis step in face coordinates, where G^T is one to one (1D, pinned).

    A move is y = h + G^T w with w the mass moved across each face. In w the proposal is
    (I + dt D K) w = dt phi + noise, D = diag(m_f/dV), K = G L G^T = Y^T Y, phi the face
    drift (f = G^T phi), with the noise of the node form mapped to faces; symmetrized,
    every matrix is I + dt D^(1/2) K D^(1/2) or 2 I + dt D^(1/2) K D^(1/2), whose Cholesky
    factors are stable whatever the range of m, and log det C = sum log m + const. The
    proposals and densities are those of `Metropolis` (tests/test_metropolis.py checks the
    two against each other), at fewer and better-conditioned factorizations.
    """

    def __init__(self, lattice, params, h_fixed, dt):
        super().__init__(lattice, params, h_fixed, dt)
        if lattice.G.shape[0] != lattice.n - 1:
            raise ValueError("face coordinates need a one-to-one G^T (1D, pinned)")
        self.K = self.Y.T @ self.Y

    def linearization(self, h):
        lat, dt = self.lat, self.dt
        m = self.m(h[:, lat.lo_free], h[:, lat.hi_free])
        d = m / lat.dV
        root = np.sqrt(d)
        Chat = root[:, :, None] * self.K * root[:, None, :]
        eye = np.eye(Chat.shape[-1])
        one, two = eye + dt * Chat, 2.0 * eye + dt * Chat
        logdet = np.sum(np.log(d), axis=-1)
        logdet = logdet + _logdet_spd(two) - 2.0 * _logdet_spd(one)
        return {"m": m, "d": d, "one_inv": np.linalg.inv(one), "two_inv": np.linalg.inv(two),
                "f": self.face_drift(h, m), "E": self.energy(h), "logdet": logdet}

    def _log_density(self, lin, w):
        dt, d = self.dt, lin["d"]
        r = w + dt * d * _rows(w, self.K) - dt * lin["f"]
        s = r / np.sqrt(d)
        return -0.5 * np.sum(s * _apply(lin["two_inv"], s), axis=-1) / (self.kT * dt) - \
            0.5 * lin["logdet"]

    def propose(self, h, lin, xi, zeta):
        dt, d = self.dt, lin["d"]
        rhs = dt * lin["f"] + np.sqrt(2.0 * self.kT * dt * d) * xi
        rhs = rhs + np.sqrt(self.kT) * dt * d * _rows(zeta, self.Y)
        root = np.sqrt(d)
        w = root * _apply(lin["one_inv"], rhs / root)
        return h + _rows(w, self.lat.G), w


def make_scheme(lattice, params, h_fixed, dt):
    """The Metropolis step in face coordinates where they exist (1D pinned), else nodal."""
    kind = FaceMetropolis if lattice.dim == 1 and not lattice.periodic else Metropolis
    return kind(lattice, params, h_fixed, dt)
