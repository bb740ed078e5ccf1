"""Exploration, not used by tsblister: a Metropolis proposal with the mobility at the midpoint.

Issue 11 stays open because the frozen-mobility proposal of tsblister/metropolis.py is
rejected at a rate that falls only as dt^0.4 (docs/noise.md). This prototype (1D pinned,
one member at a time, dense matrices, a finite-difference Jacobian) takes

    w = -dt D(hb) G grad E(hb) + dt S(hb) + sqrt(2 kT dt D(hb)) xi,   hb = (h + y)/2,

S half the Ito face drift (the Stratonovich form), solved by fixed-point iteration on D. The
noise that maps h to y is explicit, xi_h(w), and so is that of the reverse move, -w from y
(same hb); the acceptance uses log q_h(w) = -|xi_h(w)|^2/2 + log|det d xi_h/dw|. For a
quadratic E the energy term cancels against the drift exactly, and Crank-Nicolson reflects
the stiff modes, so hb holds almost none of them and D(hb) does not see their redraws.

    python bench/midpoint_prototype.py acceptance --dt 3.125e-8 --steps 2000
    python bench/midpoint_prototype.py gibbs --N 6 --dt 1e-4 --steps 150

Open questions before it can replace the production scheme: the exactness (the map
w -> xi may fold at high stiffness, and then q_h(w) is not the density of the fixed point
found), an analytic banded Jacobian, and batching.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tsblister.metropolis import Lattice, Metropolis  # noqa: E402
from tsblister.noise import face_normals, uniforms  # noqa: E402


class Midpoint:
    """The midpoint proposal and its density on the lattice and model of `scheme`."""

    def __init__(self, scheme):
        lat = self.lat = scheme.lat
        self.s, self.dt, self.kT, self.dV = scheme, scheme.dt, scheme.kT, lat.dV
        self.lap, self.b = lat.lap_free.toarray(), scheme.bvec
        self.G = lat.G.toarray()
        self.K = self.G @ (self.dV * self.lap.T @ self.lap) @ self.G.T

    def grad_E(self, h):
        return self.dV * self.lap @ (self.lap @ h + self.b)

    def E(self, h):
        return 0.5 * self.dV * np.sum((self.lap @ h + self.b) ** 2)

    def _D_S(self, hb):
        lat, s = self.lat, self.s
        a, c = hb[lat.lo_free], hb[lat.hi_free]
        return (s.m(a, c) / self.dV,
                0.5 * self.kT * (s.m_b(a, c) - s.m_a(a, c)) / lat.dx / self.dV)

    def xi(self, base, w):
        hb = base + 0.5 * self.G.T @ w
        if np.any(hb <= 0):
            return None
        D, S = self._D_S(hb)
        return (w + self.dt * D * (self.G @ self.grad_E(hb)) - self.dt * S) / \
            np.sqrt(2 * self.kT * self.dt * D)

    def log_q(self, base, w):
        x = self.xi(base, w)
        if x is None:
            return -np.inf
        eps = 1e-6 * max(np.abs(w).max(), 1e-12)
        J = np.empty((w.size, w.size))
        for j in range(w.size):
            e = np.zeros(w.size)
            e[j] = eps
            up, down = self.xi(base, w + e), self.xi(base, w - e)
            if up is None or down is None:
                return -np.inf
            J[:, j] = (up - down) / (2 * eps)
        return -0.5 * x @ x + np.linalg.slogdet(J)[1]

    def propose(self, h, xi):
        w = np.zeros(self.G.shape[0])
        for _ in range(100):
            hb = h + 0.5 * self.G.T @ w
            if np.any(hb <= 0):
                return None
            D, S = self._D_S(hb)
            A = np.eye(w.size) + 0.5 * self.dt * D[:, None] * self.K
            rhs = -self.dt * D * (self.G @ self.grad_E(h)) + self.dt * S + \
                np.sqrt(2 * self.kT * self.dt * D) * xi
            new = np.linalg.solve(A, rhs)
            if np.abs(new - w).max() <= 1e-14 * np.abs(new).max():
                return new
            w = new
        return None

    def step(self, h, xi, u):
        """One Metropolis step: (new h, accepted)."""
        w = self.propose(h, xi)
        if w is None:
            return h, False
        y = h + self.G.T @ w
        if np.any(y <= 0):
            return h, False
        log_alpha = -(self.E(y) - self.E(h)) / self.kT + self.log_q(y, -w) - self.log_q(h, w)
        return (y, True) if np.log(u) < log_alpha else (h, False)


def noise(seed, k, n, lat):
    return (face_normals(seed, np.array([k]), n, 0, 0, lat.lo, lat.component)[0],
            uniforms(seed, np.array([k]), n)[0])


def acceptance(args):
    """options/n8.opts from its initial blister: the midpoint proposal against the scheme."""
    from petsc4py import PETSc

    from tsblister.batch import BatchEnsemble
    from tsblister.options import read_options

    root = Path(__file__).resolve().parents[1]
    opts = {}
    for line in open(root / "options/n8.opts"):
        words = line.split("#")[0].split()
        if words and words[0].startswith("-blister_"):
            opts[words[0][1:]] = words[1]
    opts.update(blister_dt=repr(args.dt), blister_noise_dt=repr(args.dt))
    PETSc.Options().setValue("da_grid_x", "41")
    params = read_options(opts)
    ens = BatchEnsemble(PETSc.COMM_SELF, params)
    scheme = Metropolis(ens.lattice, params, ens.h_fixed, args.dt)
    mid, h0 = Midpoint(scheme), ens.h_start[ens.lattice.free]
    started, counts = time.perf_counter(), [0, 0]
    for k in range(args.members):
        h = h0.copy()
        for n in range(args.steps):
            h, ok = mid.step(h, *noise(params["seed"], k, n, ens.lattice))
            counts[0] += ok
        h = h0[None, :].copy()
        lin = scheme.linearization(h)
        for n in range(args.steps):
            h, lin, ok, _ = scheme.step(h, lin, *scheme.inputs(np.array([k]), n, 0, 0))
            counts[1] += ok[0]
    total = args.members * args.steps
    print(f"n8.opts, dt = {args.dt:g}, {args.steps} steps of {args.members} members: accepted "
          f"{counts[0] / total:.3f} (midpoint), {counts[1] / total:.3f} (tsblister's scheme); "
          f"{time.perf_counter() - started:.0f} s")


def gibbs(args):
    """A pinned flat film (17 nodes, h = 1 at the ends): chains from exact Gibbs samples;
    z-scores of the mode variances and of P(h < the exact 10% quantile)."""
    n, chains = 17, args.chains
    lat = Lattice((n,), (2.0 / (n - 1),), periodic=False)
    params = dict(N=args.N, ito_correction=True, mobility="entropy", vdw=0.0, spring=0.0,
                  spring_length=0.5, seed=7)
    scheme = Metropolis(lat, params, np.ones(2), args.dt)
    mid, m = Midpoint(scheme), lat.n
    q, _ = np.linalg.qr(np.hstack([np.ones((m, 1)), np.eye(m)[:, :-1]]))
    P = q[:, 1:]
    lam, V = np.linalg.eigh(P.T @ (lat.dV * mid.lap.T @ mid.lap) @ P)
    factor = np.linalg.cholesky(mid.kT * P @ np.linalg.inv(P.T @ (lat.dV * mid.lap.T @ mid.lap)
                                                          @ P) @ P.T + 1e-14 * np.eye(m))
    rng = np.random.default_rng(1)

    def exact(count):
        out = []
        while len(out) < count:
            z = 1.0 + factor @ rng.standard_normal(m)
            if np.all(z > 0):
                out.append(z)
        return np.array(out)

    reference, start = exact(40000), exact(chains)
    films, accepted = [], 0
    for k in range(chains):
        h = start[k].copy()
        for s in range(args.steps):
            h, ok = mid.step(h, *noise(7, k, s, lat))
            accepted += ok
            if s % 5 == 4:
                films.append(h.copy())
    X = np.array(films).reshape(chains, -1, m)
    power = np.mean(((X - 1.0) @ P @ V) ** 2, axis=1)
    ref = ((reference - 1.0) @ P @ V) ** 2
    z = (power.mean(0) - ref.mean(0)) / np.sqrt(power.var(0, ddof=1) / chains +
                                                 ref.var(0) / len(ref))
    q10 = np.quantile(reference, 0.1)
    f = np.mean(X < q10, axis=(1, 2))
    print(f"N = {args.N}, dt = {args.dt:g} (a_max dt = {(4 / lat.dx[0] ** 2) ** 3 * args.dt:.2g}), "
          f"{chains} chains: accepted {accepted / (chains * args.steps):.3f}; mode variance "
          f"z max {np.abs(z).max():.2f} ({' '.join(f'{v:+.1f}' for v in z)}); P(h < q10) z "
          f"{(f.mean() - 0.1) / (f.std(ddof=1) / np.sqrt(chains)):+.2f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("acceptance", "gibbs"))
    ap.add_argument("--dt", type=float, default=3.125e-8)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--members", type=int, default=2)
    ap.add_argument("--chains", type=int, default=64)
    ap.add_argument("--N", type=float, default=6.0)
    args = ap.parse_args()
    (acceptance if args.what == "acceptance" else gibbs)(args)


if __name__ == "__main__":
    main()
