"""The Metropolis-adjusted stochastic step with the frozen-mobility proposal
(-blister_noise_scheme metropolis; steppers.midpoint builds on it).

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

from ..banded import BandedCholesky, DenseCholesky
from ..jacobian import mobility_derivatives
from ..lattice import matvec
from ..model import adhesion_pressure
from ..noise import auxiliary_normals, face_normals, uniforms


def adhesion_energy(h, vdw, spring, spring_length):
    """e with de/dh = model.adhesion_pressure: -vdw/(6 h^2) + (spring/2)(h - l)^2."""
    e = 0.0
    if vdw:
        e = e - vdw / (6.0 * h ** 2)
    if spring:
        e = e + 0.5 * spring * (h - spring_length) ** 2
    return e


def tally_of(accepted, positive):
    """(moves, rejected, nonpositive) per member of a step that makes one move a member."""
    return np.array([np.ones_like(accepted), ~accepted, ~positive], dtype=np.int64)


class Metropolis:
    """The Metropolis step of a batch of members on a `Lattice` (arrays: (members, nodes)
    for heights, (members, faces) for face quantities)."""

    def __init__(self, lattice, params, h_fixed, dt):
        self.lat = lat = lattice
        self.params, self.h_fixed = params, h_fixed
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

    def with_dt(self, dt):
        """The same scheme with step dt (a piece of -blister_dt_doubling_times)."""
        return type(self)(self.lat, self.params, self.h_fixed, dt)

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
        psi = matvec(self.lat.lap_free, h) + self.bvec
        e = 0.5 * np.sum(psi * psi, axis=-1)
        if any(self.adhesion[:2]):
            e = e + np.sum(adhesion_energy(h, *self.adhesion), axis=-1)
        return self.lat.dV * e

    def energy_gradient(self, h):
        """dE/dh = dV p (p = lap psi + p_adhesion, psi = 0 on the pinned boundary)."""
        lap = self.lat.lap_free  # symmetric on the free nodes
        p = matvec(lap, matvec(lap, h) + self.bvec)
        if any(self.adhesion[:2]):
            p = p + adhesion_pressure(h, *self.adhesion)
        return self.lat.dV * p

    def face_drift(self, h, m):
        """phi with drift = G^T phi: the face fluxes of -A grad E + kT div A for face
        mobilities m."""
        lat = self.lat
        q = m * matvec(lat.G, self.energy_gradient(h))
        if self.ito:
            a, b = h[:, lat.lo_free], h[:, lat.hi_free]
            q = q - self.kT * (self.m_b(a, b) - self.m_a(a, b)) / lat.dx
        return -q / lat.dV

    def drift(self, h, m):
        """-A grad E + kT div A on the free nodes, for face mobilities m."""
        return matvec(self.lat.GT, self.face_drift(h, m))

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
        r = w + dt * d * matvec(self.YT, matvec(self.Y, w)) - dt * lin["f"]
        u = matvec(self.Y, r)
        quad = 0.5 * (np.sum(r * r / d, axis=-1) -
                      dt * np.sum(u * self.cholesky.solve(lin["two"], u), axis=-1))
        if self.circulation is not None:  # marginal over the moves w + R c of the same y
            b = matvec(self.RT, r / d)
            quad = quad - 0.5 * np.sum(b * self.circulation.solve(lin["circulation"], b), axis=-1)
        return -0.5 * quad / (self.kT * dt) - 0.5 * lin["logdet"]

    def propose(self, h, lin, xi, zeta):
        """The proposal y from h for face normals xi (members, faces) and auxiliary normals
        zeta (members, rows of Y); also its face move w. (I + dt D K)^(-1) b is
        b - dt D Y^T (I + dt C)^(-1) Y b."""
        dt, d = self.dt, lin["d"]
        b = dt * lin["f"] + np.sqrt(2.0 * self.kT * dt * d) * xi
        b = b + np.sqrt(self.kT) * dt * d * matvec(self.YT, zeta)
        w = b - dt * d * matvec(self.YT, self.cholesky.solve(lin["one"], matvec(self.Y, b)))
        return h + matvec(self.lat.GT, w), w

    def step(self, h, lin, xi, zeta, uniform):
        """One Metropolis step of every member: (new h, its linearization, tally), tally
        (3, members) the step's moves, rejected moves and moves without a positive
        proposal (here one move a step)."""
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
        return np.where(accept[:, None], y, h), new, tally_of(accept, positive)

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
