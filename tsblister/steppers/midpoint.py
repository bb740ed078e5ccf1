"""The Metropolis step with the implicit-midpoint proposal (-blister_noise_scheme
midpoint, 1D pinned): the Midpoint scheme, and its compiled kernels.

The kernels: Newton for the implicit-midpoint move, its banded Jacobian and LU, and the
Metropolis test, per member.

Why compiled: a 1D film of 41 nodes gives arrays of a few hundred numbers, where each numpy
or LAPACK call costs more in Python than in arithmetic, and a step makes about 11 Newton
iterations of a dozen calls each. numba (0.68, a NumFOCUS project with wheels for every
CPython and NumPy we pin) compiles these loops once and caches them beside the module; one
member is one pass over its nodes, so the batch changes nothing in a member's numbers.

On the free nodes i = 0..n-1 of a pinned grid (the fixed ends hl, hr outside them) and the
faces f = 0..n-2 between free nodes f and f + 1, with G the face gradient:

    hb = base + G^T w / 2,   D = m(hb_f, hb_f+1)/dV,   g = G dE/dh(hb),
    xi(w) = (w + dt D g - [dt kT (m_b - m_a)/(2 dx dV)]) / sqrt(2 kT dt D),

the bracket the Ito drift's half (the Stratonovich form), and the Jacobian

    d xi/dw = diag(u) + (diag(lo) P_lo + diag(hi) P_hi + diag(u dt D) G H(hb) G^T)/2,

u = 1/sqrt(2 kT dt D), P_lo and P_hi the rows of G^T at each face's two nodes, and
H = dV lap^2 + dV diag(p_adhesion'(hb)) the Hessian of E. G (dV lap^2) G^T does not depend
on the state, so it is assembled once as a band (`constant_band`).
"""

import numpy as np
from numba import njit

from ..banded import lu_factor, lu_solve, lu_width
from ..jacobian import mobility_point, skew_point
from ..options import InputError
from .metropolis import Metropolis, tally_of

KL = 3  # the bandwidth of G lap^2 G^T in 1D: the Jacobian has 7 diagonals
WIDTH = lu_width(KL)


def constant_band(lattice):
    """The band (faces, 2 KL + 1) of G (dV lap^2) G^T: entry [f, KL + d] is (f, f + d)."""
    K = (lattice.G @ (lattice.dV * (lattice.lap_free @ lattice.lap_free)) @ lattice.GT).tocoo()
    if np.any(np.abs(K.row - K.col) > KL):
        raise ValueError("midpoint: the grid is not 1D")
    band = np.zeros((K.shape[0], 2 * KL + 1))
    np.add.at(band, (K.row, KL + K.col - K.row), K.data)
    return band


class Model:
    """The constants of a member's step, packed for the kernels."""

    def __init__(self, lattice, params, h_fixed, dt):
        self.band = constant_band(lattice)
        self.fixed = np.asarray(h_fixed, dtype=float)
        self.scalars = np.array([lattice.spacing[0], dt, 0.5 * params["N"] ** 2, params["vdw"],
                                 params["spring"], params["spring_length"]])
        self.flags = np.array([bool(params["ito_correction"]),
                               params["mobility"] == "entropy"])


# The two neighbour loops below fill whole vectors: a compiled helper called once a node,
# with an array argument, costs about 40 ns a call in reference counting (numba 0.68 does
# not prune it across the helper's branches), ten times the arithmetic of the node.
@njit(cache=True)
def _gt(w, out):
    """dx G^T w into out: at each free node the face values west minus east of it, closed at
    the ends."""
    n = out.size
    for i in range(n):
        west = w[i - 1] if i > 0 else 0.0
        east = w[i] if i < n - 1 else 0.0
        out[i] = west - east


@njit(cache=True)
def _lap(h, fixed, out):
    """dx^2 lap h into out on the free nodes, the fixed values outside."""
    n = h.size
    for i in range(n):
        left = h[i - 1] if i > 0 else fixed[0]
        right = h[i + 1] if i < n - 1 else fixed[1]
        out[i] = left - 2.0 * h[i] + right


@njit(cache=True)
def energy(h, fixed, s):
    """E = dV sum(psi^2/2 + e_adhesion(h)) on the free nodes, psi = lap h."""
    dx, vdw, spring, length = s[0], s[3], s[4], s[5]
    n, e = h.size, 0.0
    lap = np.empty(n)
    _lap(h, fixed, lap)
    for i in range(n):
        psi = lap[i] / (dx * dx)
        e += 0.5 * psi * psi
        if vdw:
            e -= vdw / (6.0 * h[i] ** 2)
        if spring:
            e += 0.5 * spring * (h[i] - length) ** 2
    return dx * e


_PINNED_PSI = np.zeros(2)  # psi on the two fixed ends (a compile-time constant)


@njit(cache=True)
def _energy_gradient(h, fixed, s, psi, out):
    """dE/dh = dV (lap psi + p_adhesion), psi = 0 on the pinned boundary."""
    dx, vdw, spring, length = s[0], s[3], s[4], s[5]
    n, inv = h.size, 1.0 / (dx * dx)
    _lap(h, fixed, psi)
    for i in range(n):
        psi[i] *= inv
    _lap(psi, _PINNED_PSI, out)
    for i in range(n):
        out[i] = dx * out[i] * inv
    if vdw or spring:
        for i in range(n):
            out[i] += dx * (vdw / (3.0 * h[i] ** 3) + spring * (h[i] - length))


@njit(cache=True)
def _noise_of(base, w, fixed, s, flags, hb, eg, psi, x, parts):
    """xi_base(w) into x; False where hb <= 0. parts[:, f] keeps (u, D, g, r, m_a, m_b) of
    face f for the Jacobian."""
    dx, dt, kT = s[0], s[1], s[2]
    n, inv = base.size, 1.0 / dx
    positive = True
    _gt(w, hb)
    for i in range(n):
        hb[i] = base[i] + 0.5 * hb[i] * inv
        positive &= hb[i] > 0.0
    if not positive:
        return False
    _energy_gradient(hb, fixed, s, psi, eg)
    ito = 0.5 * dt * kT * inv * inv if flags[0] else 0.0
    for f in range(n - 1):
        m, m_a, m_b = mobility_point(hb[f], hb[f + 1], flags[1])
        D = m * inv
        g = (eg[f + 1] - eg[f]) * inv
        r = w[f] + dt * D * g - ito * (m_b - m_a)
        u = 1.0 / np.sqrt(2.0 * kT * dt * D)
        x[f] = u * r
        parts[0, f], parts[1, f], parts[2, f] = u, D, g
        parts[3, f], parts[4, f], parts[5, f] = r, m_a, m_b
    return True


@njit(cache=True)
def _jacobian(hb, s, flags, band, parts, ab):
    """The band of d xi/dw into ab (row f, column f + d at ab[f, KL + d]; the rest zero)."""
    dx, dt, kT, vdw, spring = s[0], s[1], s[2], s[3], s[4]
    F = hb.size - 1
    ab[:] = 0.0
    inv = 1.0 / (dx * dx)
    for f in range(F):
        u, D, g, r, m_a, m_b = (parts[0, f], parts[1, f], parts[2, f], parts[3, f],
                                parts[4, f], parts[5, f])
        c = u * (dt * g - 0.5 * r / D) / dx
        lo, hi = c * m_a, c * m_b
        if flags[0]:
            sa, sb = skew_point(hb[f], hb[f + 1], flags[1])
            q = 0.5 * dt * kT * u / (dx * dx)
            lo += q * sa
            hi += q * sb
        k = 0.5 * u * dt * D
        for d in range(-KL, KL + 1):
            if 0 <= f + d < F:
                ab[f, KL + d] = k * band[f, KL + d]
        if vdw or spring:  # G diag(dV p_adhesion') G^T
            v0 = dx * (spring - vdw / hb[f] ** 4)
            v1 = dx * (spring - vdw / hb[f + 1] ** 4)
            ab[f, KL] += k * (v0 + v1) * inv
            if f > 0:
                ab[f, KL - 1] -= k * v0 * inv
            if f < F - 1:
                ab[f, KL + 1] -= k * v1 * inv
        ab[f, KL] += u + 0.5 * (-lo + hi) / dx
        if f > 0:
            ab[f, KL - 1] += 0.5 * lo / dx
        if f < F - 1:
            ab[f, KL + 1] -= 0.5 * hi / dx


@njit(cache=True)
def fraction_to_boundary(hb, fall):
    """The fraction of a Newton step that takes no node of hb below a tenth of its value,
    hb falling by `fall` over the whole step (at most 1)."""
    room = 1.0
    for i in range(hb.size):
        if fall[i] > 0.0 and 0.9 * hb[i] / fall[i] < room:
            room = 0.9 * hb[i] / fall[i]
    return room


@njit(cache=True)
def newton(base, target, w, fixed, s, flags, band, steps, tol, hb, eg, psi, x, parts, ab,
           piv, step):
    """The move w with xi_base(w) = target, by Newton from w (in place): solved or not. A
    Newton step that would take a node of hb below a tenth of its value is shortened to
    stop there (the fraction-to-the-boundary rule), so hb stays > 0; x and parts are left
    at the final w."""
    n = base.size
    F = n - 1
    for _ in range(steps):
        if not _noise_of(base, w, fixed, s, flags, hb, eg, psi, x, parts):
            return False
        done = True
        for f in range(F):
            if not abs(x[f] - target[f]) <= tol:
                done = False
                break
        if done:
            return True
        _jacobian(hb, s, flags, band, parts, ab)
        if not np.isfinite(lu_factor(ab, piv, KL)):
            return False
        for f in range(F):
            step[f] = x[f] - target[f]
        lu_solve(ab, piv, step, KL)
        _gt(step, psi)  # psi: scratch until the next _noise_of
        for i in range(n):
            psi[i] = 0.5 * psi[i] / s[0]  # hb falls by G^T step / 2
        room = fraction_to_boundary(hb, psi)
        for f in range(F):
            if not np.isfinite(step[f]):
                return False
            w[f] -= room * step[f]
    return False


@njit(cache=True)
def steps(h, E, xi, log_u, fixed, s, flags, band, newton_steps, newton_tol, return_tol,
          accepted, positive):
    """One midpoint Metropolis step of every member: rows of h and E are updated in place
    where accepted."""
    B, n = h.shape
    F = n - 1
    hb, eg, psi, y = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    x_f, x_r, x, step, w, back = (np.empty(F), np.empty(F), np.empty(F), np.empty(F),
                                  np.empty(F), np.empty(F))
    parts, ab, piv = np.empty((6, F)), np.empty((F, WIDTH)), np.empty(F, np.int64)
    for k in range(B):
        base = h[k]
        w[:] = 0.0
        accepted[k], positive[k] = False, False
        if not newton(base, xi[k], w, fixed, s, flags, band, newton_steps, newton_tol, hb,
                      eg, psi, x_f, parts, ab, piv, step):
            continue
        ok = True
        _gt(w, y)
        for i in range(n):
            y[i] = base[i] + y[i] / s[0]
            ok = ok and y[i] > 0.0
        if not ok:
            continue
        positive[k] = True
        log_alpha, E_y = log_ratio(base, E[k], w, y, x_f, fixed, s, flags, band,
                                   newton_steps, newton_tol, return_tol, hb, eg, psi, x_r, x,
                                   parts, ab, piv, step, back)
        if log_u[k] < log_alpha:
            accepted[k] = True
            E[k] = E_y
            h[k, :] = y


@njit(cache=True)
def log_ratio(base, E_base, w, y, x_f, fixed, s, flags, band, newton_steps, newton_tol,
              return_tol, hb, eg, psi, x_r, x, parts, ab, piv, step, back):
    """(log of the acceptance ratio, E(y)) of the move w from base to y: -inf unless Newton
    from y for the reverse noise returns to -w. hb, parts and x_f = xi_base(w) come as
    Newton left them at w."""
    F = w.size
    kT = s[2]
    _jacobian(hb, s, flags, band, parts, ab)
    logdet_f = lu_factor(ab, piv, KL)
    if not np.isfinite(logdet_f):
        return -np.inf, 0.0
    for f in range(F):
        back[f] = -w[f]
    if not _noise_of(y, back, fixed, s, flags, hb, eg, psi, x_r, parts):
        return -np.inf, 0.0
    _jacobian(hb, s, flags, band, parts, ab)
    logdet_r = lu_factor(ab, piv, KL)
    quad = 0.0
    for f in range(F):
        quad += x_f[f] * x_f[f] - x_r[f] * x_r[f]
    back[:] = 0.0
    if not newton(y, x_r, back, fixed, s, flags, band, newton_steps, newton_tol, hb, eg,
                  psi, x, parts, ab, piv, step):
        return -np.inf, 0.0
    size, miss = 0.0, 0.0
    for f in range(F):
        size = max(size, abs(w[f]))
        miss = max(miss, abs(back[f] + w[f]))
    if not miss <= return_tol * size:
        return -np.inf, 0.0
    E_y = energy(y, fixed, s)
    return -(E_y - E_base) / kT + 0.5 * quad + logdet_r - logdet_f, E_y


@njit(cache=True)
def solve(base, target, w, fixed, s, flags, band, newton_steps, newton_tol, solved):
    """newton for every member (rows of w, in place)."""
    B, n = base.shape
    F = n - 1
    hb, eg, psi = np.empty(n), np.empty(n), np.empty(n)
    x, step, parts = np.empty(F), np.empty(F), np.empty((6, F))
    ab, piv = np.empty((F, WIDTH)), np.empty(F, np.int64)
    for k in range(B):
        solved[k] = newton(base[k], target[k], w[k], fixed, s, flags, band, newton_steps,
                           newton_tol, hb, eg, psi, x, parts, ab, piv, step)


@njit(cache=True)
def log_ratios(base, E_base, w, fixed, s, flags, band, newton_steps, newton_tol, return_tol,
               out, E_y):
    """log_ratio of the moves w (rows) from base, which hold hb > 0."""
    B, n = base.shape
    F = n - 1
    hb, eg, psi, y = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    x_f, x_r, x, step, back = np.empty(F), np.empty(F), np.empty(F), np.empty(F), np.empty(F)
    parts, ab, piv = np.empty((6, F)), np.empty((F, WIDTH)), np.empty(F, np.int64)
    for k in range(B):
        _noise_of(base[k], w[k], fixed, s, flags, hb, eg, psi, x_f, parts)
        _gt(w[k], y)
        for i in range(n):
            y[i] = base[k, i] + y[i] / s[0]
        out[k], E_y[k] = log_ratio(base[k], E_base[k], w[k], y, x_f, fixed, s, flags, band,
                                   newton_steps, newton_tol, return_tol, hb, eg, psi, x_r, x,
                                   parts, ab, piv, step, back)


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
    reverse move from y is -w, with the same hb. Newton's method (the analytic banded
    Jacobian of bandwidth 3, the kernels above) finds w; the move is accepted only if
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
            raise InputError("-blister_noise_scheme midpoint: the whole film in one move needs "
                             "a grid where every face move moves mass (1D, -blister_bc "
                             "pinned); give -blister_block_size, or use metropolis")
        super().__init__(lattice, params, h_fixed, dt)
        self.model = Model(lattice, params, h_fixed, dt)

    def _factorizations(self):
        """None: the midpoint proposal factors its own banded Jacobian (below)."""

    def _constants(self):
        m = self.model
        return m.fixed, m.scalars, m.flags, m.band, self.NEWTON_STEPS, self.NEWTON_TOL

    def solve(self, base, target, w):
        """The move w with xi_base(w) = target, by Newton from w: (w, solved mask)."""
        w = np.array(w, dtype=float)
        solved = np.zeros(base.shape[0], bool)
        solve(np.ascontiguousarray(base), np.ascontiguousarray(target), w,
                         *self._constants(), solved)
        return w, solved

    def log_acceptance(self, h, E_h, w):
        """log of the acceptance ratio of the moves w from h (energies E_h), -inf where the
        reverse solve does not return; also E(y)."""
        out, E_y = np.empty(h.shape[0]), np.zeros(h.shape[0])
        log_ratios(np.ascontiguousarray(h), np.asarray(E_h, dtype=float),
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
        steps(h, E, np.ascontiguousarray(xi), log_u, *self._constants(),
                         self.RETURN_TOL, accepted, positive)
        return h, {"E": E}, tally_of(accepted, positive)

    def auxiliary(self, realizations, interval, level, position):
        """None: the midpoint proposal has no auxiliary noise."""
        return None
