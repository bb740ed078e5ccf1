"""The elastohydrodynamic thin-film equation as a three-field implicit residual.

    h_t = div(m(h) grad p) [+ Ito drift + noise],   psi = lap h,   p = lap psi + p_adhesion(h)

on the nodes of a `Grid`: compact second differences for lap, and a conservative flux
divergence with face fluxes m_f (p_j - p_i)/dx. The face mobility m_f (`mobility`) is
either the arithmetic mean of h^3 or the entropy mean 2 hi^2 hj^2/(hi + hj). With noise
(N > 0) the h rows also hold the Ito drift of the face noise (`ito_drift`) and, in the
implicit noise scheme, the frozen noise as a source (noise.py).

Pinned boundary (rows written where they belong): h_t = 0 keeps h at its initial value,
psi = 0, and p equals its inward neighbour (zero normal gradient). The faces between a
boundary node and its inward neighbour carry no flux, so sum(h dV) changes only by the
h rows' solver residual. The paper's p = 0 lets mass leak through
the edge at a rate eps^3 dp/dn; see docs/numerics.md.
"""

import numpy as np

from .grid import H, PSI, P


def mobility(kind):
    """The face mobility m(hi, hj) ~ h^3 of the given kind."""
    if kind == "arithmetic":
        return lambda a, b: 0.5 * (a ** 3 + b ** 3)
    if kind == "entropy":
        return lambda a, b: 2.0 * a ** 2 * b ** 2 / (a + b)
    raise ValueError(kind)


def _pair(f, axis, dim):
    """Values on the two sides of every face along `axis`, interior in the other axes."""
    lo = [slice(1, -1)] * dim
    hi = [slice(1, -1)] * dim
    lo[axis], hi[axis] = slice(0, -1), slice(1, None)
    return f[tuple(lo)], f[tuple(hi)]


def _difference(q, axis):
    """Difference of face values along `axis`: the node-centred divergence stencil."""
    hi = [slice(None)] * q.ndim
    lo = [slice(None)] * q.ndim
    hi[axis], lo[axis] = slice(1, None), slice(0, -1)
    return q[tuple(hi)] - q[tuple(lo)]


def divergence(fluxes, spacing):
    """D(q): per node, the sum over axes of the difference of its two face values over dx.

    `fluxes` holds one face array per numpy axis (y, x), in the layout of `_pair`.
    """
    dim = len(fluxes)
    return sum(_difference(q, axis) / spacing[dim - 1 - axis] for axis, q in enumerate(fluxes))


def laplacian(f, spacing):
    """Compact Laplacian of a ghosted ([ny+2,] nx+2) array on its interior nodes."""
    dim = f.ndim
    out = 0.0
    for axis in range(dim):
        dx = spacing[dim - 1 - axis]
        lo, hi = _pair(f, axis, dim)
        out = out + _difference(hi - lo, axis) / dx ** 2
    return out


def _close(q, axis, closed_faces):
    """Zero the face values of `q` (faces along `axis`) that are closed (the boundary)."""
    for ax, k in closed_faces:
        if ax == axis:
            idx = [slice(None)] * q.ndim
            idx[axis] = k
            q[tuple(idx)] = 0.0
    return q


def flux_divergence(h, p, spacing, face_mobility, closed_faces=()):
    """div(m grad p) on interior nodes: sum over axes of the difference of face fluxes.

    `closed_faces` lists (axis, face index) pairs that carry no flux (the boundary).
    """
    dim = h.ndim
    fluxes = []
    for axis in range(dim):
        h_lo, h_hi = _pair(h, axis, dim)
        p_lo, p_hi = _pair(p, axis, dim)
        flux = face_mobility(h_lo, h_hi) * (p_hi - p_lo) / spacing[dim - 1 - axis]
        fluxes.append(_close(flux, axis, closed_faces))
    return divergence(fluxes, spacing)


def mobility_skew(kind):
    """dm/dh_lo - dm/dh_hi of the face mobility m(h_lo, h_hi): the Ito drift's face term."""
    if kind == "arithmetic":
        return lambda a, b: 1.5 * (a ** 2 - b ** 2)
    if kind == "entropy":
        return lambda a, b: 4.0 * a * b * (b - a) / (a + b)
    raise ValueError(kind)


def ito_drift(h, spacing, N, skew, closed_faces=()):
    """The Ito drift kT sum_j dA_ij/dh_j, kT = N^2/2, of the face noise.

    The noise increment has covariance N^2 dt A with A = D diag(m_f) D^T / dV, the same A
    whose gradient flow -A dE/dh is the deterministic flux (E = dV sum (lap h)^2 / 2). The
    Gibbs measure exp(-E/kT) is invariant only with this drift (Gess, Gvalani, Kunick and
    Otto 2023); without it Ito noise piles the density up where the mobility vanishes.
    Per node it is (N^2/(2 dV)) D(c) with c_f = (dm_f/dh_lo - dm_f/dh_hi)/dx on open faces.
    """
    dim = h.ndim
    faces = []
    for axis in range(dim):
        h_lo, h_hi = _pair(h, axis, dim)
        c = skew(h_lo, h_hi) / spacing[dim - 1 - axis]
        faces.append(_close(c, axis, closed_faces))
    return 0.5 * N ** 2 / float(np.prod(spacing)) * divergence(faces, spacing)


def adhesion_pressure(h, vdw, spring, spring_length):
    """Pressure of the adhesion: dE/dh of E = -vdw/(6 h^2) + (spring/2) (h - l)^2.

    van der Waals attraction gives +vdw/(3 h^3) (the paper's p_vdW = A/(3 h^3)), the
    springs a restoring spring (h - l). The paper's p_s = K (1 - h/l) is the springs' pull
    on the sheet; in the fluid pressure it enters with the opposite sign, and S = K L^4/B
    is dimensionless only for the force per area K (h - l).
    """
    p = 0.0
    if vdw:
        p = p + vdw / (3.0 * h ** 3)
    if spring:
        p = p + spring * (h - spring_length)
    return p


class Blister:
    """Application context: the grid, the parameters and the residual of the model."""

    def __init__(self, grid, params):
        self.grid = grid
        self.params = params
        self.face_mobility = mobility(params["mobility"])
        self.skew = mobility_skew(params["mobility"])
        self.ito = params["N"] > 0 and params["ito_correction"]
        # ts_midpoint: the midpoint mobility of the noise supplies half of the Ito drift
        self.midpoint = params["N"] > 0 and params["noise_scheme"] == "ts_midpoint"
        self.ito_scale = 0.5 if self.midpoint else 1.0
        self.stage = None  # ts_midpoint: (ts) -> None, readies the noise of the step
        self.local = grid.da.createLocalVec()
        self.boundary = grid.boundary_mask()
        self.noise_source = None  # implicit noise scheme: ghosted state -> dh/dt, owned nodes
        self.adhesion = (params["vdw"], params["spring"], params["spring_length"])

    # ----- initial state -----
    def initial_height(self):
        p = self.params
        if p["ic"] == "flat":
            return np.full(self.grid.owned_shape[:-1], p["h0"])
        return p["eps"] + 1.0 - np.tanh(50.0 * self.grid.radius2())

    def initial_state(self):
        U = self.grid.da.createGlobalVec()
        u = self.grid.owned(U, readonly=False)
        u[...] = 0.0
        u[..., H] = self.initial_height()
        self.make_consistent(U)
        return U

    def make_consistent(self, U):
        """Set psi = lap h and p = lap psi + p_adhesion (with their boundary rows) from h."""
        g, s = self.grid, self.grid.spacing
        for field, source in ((PSI, H), (P, PSI)):
            gh = g.ghosted(U, self.local)
            u = g.owned(U, readonly=False)
            u[..., field] = laplacian(gh[..., source], s)
            if field == PSI:
                u[self.boundary, PSI] = 0.0
            else:
                u[..., P] += adhesion_pressure(u[..., H], *self.adhesion)
        if g.boundary_slabs:
            gh = g.ghosted(U, self.local)
            u = g.owned(U, readonly=False)
            for own, nb in g.boundary_slabs:
                u[own + (P,)] = gh[nb + (P,)]

    # ----- residual -----
    def residual(self, gu, udot, f):
        """F(U, Udot) on the owned nodes from a ghosted state `gu`; writes into `f`."""
        s = self.grid.spacing
        core = (slice(1, -1),) * self.grid.dim
        h, psi, p = gu[..., H], gu[..., PSI], gu[..., P]
        f[..., H] = udot[..., H] - flux_divergence(h, p, s, self.face_mobility,
                                                           self.grid.closed_faces)
        if self.ito:
            f[..., H] -= self.ito_scale * ito_drift(h, s, self.params["N"], self.skew,
                                                    self.grid.closed_faces)
        f[..., PSI] = psi[core] - laplacian(h, s)
        f[..., P] = p[core] - laplacian(psi, s) - adhesion_pressure(h[core], *self.adhesion)
        if self.grid.boundary_slabs:
            f[self.boundary, H] = udot[self.boundary, H]
            f[self.boundary, PSI] = psi[core][self.boundary]
            for own, nb in self.grid.boundary_slabs:
                f[own + (P,)] = p[core][own] - gu[nb + (P,)]

    def ifunction(self, ts, t, U, Udot, F):
        """TS IFunction callback. A state with h <= 0 is outside the model's domain: the
        residual is NaN, SNES fails, and TS retries the step with a smaller dt. The midpoint
        form (ts_midpoint) solves for the stage X, and its end point X + dt Xdot/2 must be
        positive too."""
        g = self.grid
        if self.stage is not None:
            self.stage(ts)
        gu = g.ghosted(U, self.local)
        f = g.owned(F, readonly=False)
        udot = g.owned(Udot)
        self.residual(gu, udot, f)
        if self.noise_source is not None:
            f[..., H] -= self.noise_source(gu)
        h = g.owned(U)[..., H]
        if self.midpoint and h.size:
            h = np.minimum(h, h + 0.5 * ts.getTimeStep() * udot[..., H])
        if h.size and h.min() <= 0.0:
            f[...] = np.nan
