"""An independent reference for the noisy runs: plain Euler-Maruyama on the discrete SDE
of options/n8.opts (1D) or of Figure 2's 2D film (--dim 2), written from the equations alone
(no tsblister stepper code), at a dt below the explicit limit of the stiffest mode, against
the project's ensembles.

    dh = G^T [-(m/dV) G grad E + kT (m_b - m_a)/(dx dV)] dt + sqrt(2 kT dt / dV) G^T (sqrt(m) xi)

on the free nodes of a pinned grid (the boundary fixed, psi = 0 there, no flux through the
faces to the fixed nodes), E = dV sum psi^2/2, psi = lap h, m the entropy face mobility
2 a^2 b^2/(a + b) of the face's lower and upper node a, b and kT = N^2/2. EM's weak error
is O(dt), largest in the stiffest modes (the variance of a mode with rate a is 1/(1 - a dt/2)
of the exact one), so two dt are run and compared. With --path-level, xi is tsblister's
Brownian path (noise.face_normals' Philox keys and bridge) at dt = noise_dt/2^level, so
each realization pairs with the ensembles' realization of the same number; without, numpy
draws its own. In 2D each noise interval takes the coarsest dt = noise_dt/2^k with
a_max dt <= --target (a_max from the largest height), down to 2^-(path level). The heights at
the save times go through tsblister.diagnostics (the measurement, not the dynamics).

    python bench/em_reference.py --path-level 12 --members 160 --part 0 --parts 2 --out out/em/path12
    python bench/em_reference.py --path-level 12 --members 160 --part 1 --parts 2 --out out/em/path12
    python bench/em_reference.py --path-level 12 --compare out/em/path12 out/dt_study/dt2.h5 ...
    python bench/em_reference.py --dim 2 --N 1 --noise-dt 1.6e-6 --path-seed 0 --path-level 18 \
        --members 12 --times 1.6e-5 3.2e-5 6.4e-5 1.28e-4 2.56e-4 --t-end 2.56e-4 --out out/em2d/N1
"""

import argparse
import glob
import sys
import time
from pathlib import Path

import h5py
import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tsblister.diagnostics import Diagnostics  # noqa: E402
from tsblister.noise import _philox  # noqa: E402  (the path's random words, not its dynamics)

TIMES = (1e-5, 3.16e-5, 1e-4, 3.16e-4, 1e-3, 3.16e-3, 1e-2)


@njit(cache=True)
def _face_move(a, b, p_a, p_b, dx, dV, dt, kT, amp, z):
    """The mass a face carries to its lower node a from its upper node b in one step: the
    flux m (p_b - p_a)/dx, the Ito drift's -kT (m_b - m_a)/(dx dV) and amp sqrt(m) z of
    noise, m the entropy mobility."""
    s = a + b
    m = 2.0 * a * a * b * b / s
    m_a = 2.0 * a * b * b * (a + 2.0 * b) / (s * s)
    m_b = 2.0 * a * a * b * (b + 2.0 * a) / (s * s)
    flux = m * (p_b - p_a) / dx - kT * (m_b - m_a) / (dx * dV)
    return dt * flux / dx + amp * np.sqrt(max(m, 0.0)) * z


@njit(cache=True)
def _step(h, dx, dt, kT, amp, xi, psi, p, q):
    """One Euler-Maruyama step of h (all nodes, the two ends fixed) in place, face f between
    the free nodes f and f + 1 taking amp sqrt(m_f) xi[f - 1] of noise; whether h > 0."""
    n = h.size
    for i in range(1, n - 1):
        psi[i] = (h[i - 1] - 2.0 * h[i] + h[i + 1]) / (dx * dx)
    for i in range(1, n - 1):  # psi = 0 on the fixed ends
        p[i] = (psi[i - 1] - 2.0 * psi[i] + psi[i + 1]) / (dx * dx)
    for f in range(1, n - 2):
        q[f] = _face_move(h[f], h[f + 1], p[f], p[f + 1], dx, dx, dt, kT, amp, xi[f - 1])
    positive = True
    for i in range(1, n - 1):  # h_i += q_i - q_(i-1), the faces to the fixed ends closed
        h[i] += (q[i] if i < n - 2 else 0.0) - (q[i - 1] if i > 1 else 0.0)
        positive = positive and h[i] > 0.0
    return positive


@njit(cache=True)
def member(h, dx, dt, kT, steps, marks, seed, out):
    """Integrate one member on numpy's normals in place; out[k] = h at step marks[k].
    Returns the number of steps that left a node with h <= 0."""
    np.random.seed(seed)
    n = h.size
    psi, p, q, xi = np.zeros(n), np.zeros(n), np.zeros(n - 1), np.zeros(n - 3)
    amp = np.sqrt(2.0 * kT * dt / dx) / dx  # dV = dx; the noise flux over dx
    bad, k = 0, 0
    for step in range(steps + 1):
        while k < marks.size and marks[k] == step:
            out[k, :] = h
            k += 1
        if step == steps:
            break
        for f in range(n - 3):
            xi[f] = np.random.standard_normal()
        bad += not _step(h, dx, dt, kT, amp, xi, psi, p, q)
    return bad


@njit(cache=True)
def _draw(seed, realization, key, nodes, node_of, component, pair, out):
    """face_normals' draw: for each face f, normal component[f] (0: the cosine, 1: the sine
    of Box-Muller) of the Philox counter (its lower node, key, realization); one Philox call
    a lower node (nodes, node_of[f] its place there; pair: scratch (2, nodes))."""
    mask = np.uint64(0xFFFFFFFF)
    k0, k1 = np.uint64(seed) & mask, (np.uint64(seed) >> np.uint64(32)) & mask
    key = np.uint64(key)
    for k in range(nodes.size):
        w0, w1, _, _ = _philox(np.uint64(nodes[k]), key & mask, (key >> np.uint64(32)) & mask,
                               np.uint64(realization), k0, k1, 10)
        radius = np.sqrt(-2.0 * np.log((np.float64(w0) + 0.5) / 2.0 ** 32))
        angle = 2.0 * np.pi * ((np.float64(w1) + 0.5) / 2.0 ** 32)
        pair[0, k], pair[1, k] = radius * np.cos(angle), radius * np.sin(angle)
    for f in range(node_of.size):
        out[f] = pair[component[f], node_of[f]]


class BrownianPath:
    """tsblister's Brownian path (noise.face_normals) on a set of faces, walked leaf by leaf
    at any level: the state of `path_leaf`."""

    def __init__(self, lower, component, levels):
        self.nodes, self.node_of = np.unique(lower, return_inverse=True)
        self.component = np.asarray(component, dtype=np.int64)
        F = lower.size
        self.inc, self.drawn = np.zeros((levels + 1, F)), np.zeros((levels + 1, F))
        self.cur, self.parent = np.full(levels + 1, -1), np.full(levels + 1, -1)
        self.pair = np.zeros((2, self.nodes.size))

    def arrays(self):
        return (self.nodes, self.node_of.astype(np.int64), self.component, self.pair,
                self.inc, self.cur, self.drawn, self.parent)


@njit(cache=True)
def path_leaf(seed, realization, interval, level, pos, nodes, node_of, component, pair, inc,
              cur, drawn, parent, z):
    """z = the path's normals over sub-interval pos of `level` of `interval` (as
    face_normals), walking the bridge depth first: inc[l] holds the increment of the
    ancestor cur[l] at level l, drawn[l] the draw of the pair of siblings parent[l] (set cur
    and parent to -1 at an interval's start), so a leaf costs one draw a face on average
    and the memory is levels x faces, not 2^level x faces."""
    F = node_of.size
    for lev in range(level + 1):
        anc = pos >> (level - lev)
        if cur[lev] == anc:
            continue
        if lev == 0:
            _draw(seed, realization, interval + 1, nodes, node_of, component, pair, inc[0])
        else:
            if parent[lev] != anc >> 1:
                key = (interval + 1) | (((lev << 24) | (anc >> 1)) << 32)
                _draw(seed, realization, key, nodes, node_of, component, pair, drawn[lev])
                parent[lev] = anc >> 1
            half = (1.0 - 2.0 * (anc & 1)) * 0.5 * 2.0 ** (-(lev - 1) / 2)
            for f in range(F):
                inc[lev, f] = 0.5 * inc[lev - 1, f] + half * drawn[lev, f]
        cur[lev] = anc
    scale = 2.0 ** (level / 2)
    for f in range(F):
        z[f] = inc[level, f] * scale


@njit(cache=True)
def _member_on_path(h, dx, kT, noise_dt, level, intervals, marks, seed, realization, out,
                    orientation, nodes, node_of, component, pair, inc, cur, drawn, parent):
    n = h.size
    sub = 1 << level
    dt = noise_dt / sub
    psi, p, q, z = np.zeros(n), np.zeros(n), np.zeros(n - 1), np.zeros(n - 3)
    amp = -orientation * np.sqrt(2.0 * kT * dt / dx) / dx
    bad, k = 0, 0
    for interval in range(intervals + 1):
        cur[:] = -1
        parent[:] = -1
        for pos in range(sub):
            step = interval * sub + pos
            while k < marks.size and marks[k] == step:
                out[k, :] = h
                k += 1
            if interval == intervals:
                return bad
            path_leaf(seed, realization, interval, level, pos, nodes, node_of, component,
                      pair, inc, cur, drawn, parent, z)
            bad += not _step(h, dx, dt, kT, amp, z, psi, p, q)
    return bad


def member_on_path(h, dx, kT, noise_dt, level, intervals, marks, seed, realization, out,
                   orientation=1.0):
    """`member` on tsblister's Brownian path of realization `realization` (noise_dt, at
    bridge level `level`: dt = noise_dt/2^level), so that it pairs with the schemes' runs
    of that realization. The schemes' face move carries mass from a face's lower node to
    its upper one along the path's normals (orientation -1: the mirror path, for tests).
    The faces between free nodes have the lower nodes 1, ..., n - 3."""
    lower = np.arange(1, h.size - 2)
    path = BrownianPath(lower, np.zeros(lower.size, dtype=np.int64), level)
    return _member_on_path(h, dx, kT, noise_dt, level, intervals, marks, seed, realization,
                           out, orientation, *path.arrays())


@njit(cache=True)
def _step2(h, nx, ny, dx, dt, kT, amp, lo, hi, z, psi, p, q):
    """One Euler-Maruyama step of a 2D film (nodes j nx + i, the boundary ring fixed, psi = 0
    there) in place, face f between free nodes lo[f] < hi[f] taking amp sqrt(m_f) z[f] of
    noise; whether h > 0."""
    inv = 1.0 / (dx * dx)
    for j in range(1, ny - 1):
        for i in range(1, nx - 1):
            k = j * nx + i
            psi[k] = (h[k - 1] + h[k + 1] + h[k - nx] + h[k + nx] - 4.0 * h[k]) * inv
    for j in range(1, ny - 1):
        for i in range(1, nx - 1):
            k = j * nx + i
            p[k] = (psi[k - 1] + psi[k + 1] + psi[k - nx] + psi[k + nx] - 4.0 * psi[k]) * inv
    for f in range(lo.size):
        q[f] = _face_move(h[lo[f]], h[hi[f]], p[lo[f]], p[hi[f]], dx, dx * dx, dt, kT, amp,
                          z[f])
    for f in range(lo.size):
        h[lo[f]] += q[f]
        h[hi[f]] -= q[f]
    positive = True
    for j in range(1, ny - 1):
        for i in range(1, nx - 1):
            positive = positive and h[j * nx + i] > 0.0
    return positive


def faces_2d(nx, ny):
    """(lower, upper, component) of the faces between two free nodes: x faces (component 0)
    then y faces (1), each keyed by its lower node, as noise.face_normals."""
    j, i = np.mgrid[1:ny - 1, 1:nx - 2]
    x_lo = (j * nx + i).ravel()
    j, i = np.mgrid[1:ny - 2, 1:nx - 1]
    y_lo = (j * nx + i).ravel()
    lo = np.concatenate([x_lo, y_lo]).astype(np.int64)
    hi = np.concatenate([x_lo + 1, y_lo + nx]).astype(np.int64)
    comp = np.concatenate([np.zeros(x_lo.size), np.ones(y_lo.size)]).astype(np.int64)
    return lo, hi, comp


@njit(cache=True)
def member_2d(h, nx, dx, kT, noise_dt, target, levels, marks, seed, realization, lo, hi,
              nodes, node_of, component, pair, inc, cur, drawn, parent, out, orientation=1.0):
    """A 2D member (nx^2 nodes) on tsblister's Brownian path of `realization`, up to the last
    of the times marks; out[k] = h at marks[k]. Each noise interval runs at the coarsest
    dt = noise_dt/2^level with a_max dt <= target, a_max = max h^3 (8/dx^2)^3 the rate of
    the stiffest mode (the largest face mobility times the largest eigenvalue of (-lap)^3),
    up to `levels` (orientation -1: the mirror path, for tests). Returns (steps that left a
    node with h <= 0, steps taken)."""
    F = lo.size
    psi, p, q, z = np.zeros(h.size), np.zeros(h.size), np.zeros(F), np.zeros(F)
    rate = (8.0 / (dx * dx)) ** 3
    bad, k, taken, interval = 0, 0, 0, 0
    while True:
        top = 0.0
        for i in range(h.size):
            top = max(top, h[i])
        level = 0
        while level < levels and rate * top ** 3 * noise_dt / 2 ** level > target:
            level += 1
        sub = 1 << level
        dt = noise_dt / sub
        amp = -orientation * np.sqrt(2.0 * kT * dt / (dx * dx)) / dx
        cur[:] = -1
        parent[:] = -1
        for pos in range(sub):
            t = (interval + pos / sub) * noise_dt
            while k < marks.size and marks[k] < t + 0.5 * dt:
                out[k, :] = h
                k += 1
            if k == marks.size:
                return bad, taken
            path_leaf(seed, realization, interval, level, pos, nodes, node_of, component,
                      pair, inc, cur, drawn, parent, z)
            bad += not _step2(h, nx, nx, dx, dt, kT, amp, lo, hi, z, psi, p, q)
            taken += 1
        interval += 1


def integrate(args):
    L, nx, eps, N = 1.0, args.nodes, 0.01, args.N
    x = np.linspace(-L, L, nx)
    dx = x[1] - x[0]
    if args.dim == 2:
        if args.path_level is None:
            raise SystemExit("em_reference.py: --dim 2 runs on tsblister's path (--path-level)")
        X, Y = np.meshgrid(x, x)  # (ny, nx): x fastest, as the nodes j nx + i
        h0 = (eps + 1.0 - np.tanh(50.0 * (X * X + Y * Y))).ravel()
        lo, hi, comp = faces_2d(nx, nx)
    else:
        h0 = eps + 1.0 - np.tanh(50.0 * x * x)
    if args.path_level is not None:
        args.dt = args.noise_dt / 2 ** args.path_level
    steps = int(round(args.t_end / args.dt))
    times = args.times or [t for t in TIMES if t <= args.t_end * (1 + 1e-9)]
    marks = np.array([round(t / args.dt) for t in times])
    mine = np.arange(args.part, args.members, args.parts)
    out = np.zeros((len(mine), marks.size, h0.size))
    bad = np.zeros(len(mine), dtype=np.int64)
    start = time.perf_counter()
    intervals = int(round(args.t_end / args.noise_dt))
    for j, r in enumerate(mine):
        h, taken = h0.copy(), 0
        if args.dim == 2:
            path = BrownianPath(lo, comp, args.path_level)
            bad[j], taken = member_2d(h, nx, dx, 0.5 * N * N, args.noise_dt, args.target,
                                      args.path_level, marks * args.dt, args.path_seed,
                                      int(r), lo, hi, *path.arrays(), out[j])
        elif args.path_level is None:
            bad[j] = member(h, dx, args.dt, 0.5 * N * N, steps, marks, args.seed + int(r),
                            out[j])
        else:
            bad[j] = member_on_path(h, dx, 0.5 * N * N, args.noise_dt, args.path_level,
                                    intervals, marks, args.path_seed, int(r), out[j])
        print(f"part {args.part}: member {r} in {time.perf_counter() - start:.0f} s"
              + (f", {taken} steps" if args.dim == 2 else ""), flush=True)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    with h5py.File(Path(args.out) / f"part{args.part}.h5", "w") as f:
        shape = (len(mine), marks.size) + (nx,) * args.dim
        f["h"], f["t"], f["realization"], f["nonpositive_steps"] = (
            out.reshape(shape), marks * args.dt, mine, bad)
        f.attrs["dt"], f.attrs["wall"], f.attrs["N"] = args.dt, time.perf_counter() - start, N


def diagnose(h):
    """The blister diagnostics of heights (members, [ny,] nx) on [-1, 1]^d, eps = 0.01."""
    sizes = h.shape[:0:-1]
    d = Diagnostics(sizes, tuple(2.0 / (n - 1) for n in sizes), 1.0, False, 0.01)
    return d(h)


def load(path):
    """(t, realizations, {R, front, H: [realizations, saves]}) of a tsblister output, or of a
    directory of part*.h5 files of heights (this script's, bench/unadjusted_midpoint.py's)."""
    if Path(path).is_dir():
        t, who, rows, bad = None, [], {q: [] for q in ("R", "front", "H")}, 0
        for part in sorted(glob.glob(str(Path(path) / "part*.h5"))):
            with h5py.File(part) as f:
                t, h = f["t"][:], f["h"][:]
                bad += int(f["nonpositive_steps"][:].sum())
                who.extend(f["realization"][:])
                d = [diagnose(h[:, k]) for k in range(t.size)]
                for q in rows:
                    rows[q].append(np.array([dk[q] for dk in d]).T)
        return t, np.array(who), {q: np.concatenate(v) for q, v in rows.items()}, bad
    with h5py.File(path) as f:
        return (f["diagnostics/t"][:], f["ensemble/realization"][:],
                {q: f["ensemble"][q][:] for q in ("R", "front", "H")}, 0)


def compare(ref, others, paired):
    """The means of `ref` beside those of `others`, the differences realization by
    realization if `paired` (the same Brownian paths), else of the means."""
    t0, who, rows, bad = load(ref)
    print(f"{ref}: {who.size} realizations, steps with h <= 0 somewhere: {bad}; "
          f"{'paired' if paired else 'unpaired'} differences (other - {ref}) in % of its "
          "mean, ± one SE over the realizations")
    data = [load(o) for o in others]
    print(f"| t | quantity | {ref} | " + " | ".join(others) + " |")
    print("|---|---|---|" + "---|" * len(others))
    common = t0 if Path(ref).is_dir() else TIMES  # an EM directory saved only what it needs
    for k, tk in enumerate(t0):
        if tk <= 0 or min(abs(np.log(tk / m)) for m in common) > 0.01:
            continue  # the common saves only
        for q in ("R", "front", "H"):
            v = rows[q][:, k]
            cells = [f"{v.mean():.4f} ± {v.std(ddof=1) / np.sqrt(v.size):.4f}"]
            for t, ids, other, _ in data:
                i = int(np.argmin(np.abs(np.log(np.maximum(t, 1e-30) / tk))))
                y = other[q][:, i]
                if paired:
                    index = {r: j for j, r in enumerate(ids)}
                    both = [j for j, r in enumerate(who) if r in index]
                    d = y[[index[r] for r in who[both]]] - v[both]
                    diff, se, m = d.mean(), d.std(ddof=1) / np.sqrt(d.size), d.size
                else:
                    diff = y.mean() - v.mean()
                    se = np.hypot(y.std(ddof=1) / np.sqrt(y.size),
                                  v.std(ddof=1) / np.sqrt(v.size))
                    m = y.size
                cells.append(f"{100 * diff / v.mean():+.2f} ± {100 * se / v.mean():.2f}% ({m})")
            print(f"| {tk:.3g} | <{q}> | " + " | ".join(cells) + " |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dim", type=int, default=1, choices=(1, 2))
    ap.add_argument("--nodes", type=int, default=41, help="nodes along x (and y)")
    ap.add_argument("--N", type=float, default=8.0, help="noise strength (options/n8.opts: 8)")
    ap.add_argument("--dt", type=float, default=1e-10)
    ap.add_argument("--t-end", type=float, default=1e-3)
    ap.add_argument("--members", type=int, default=160)
    ap.add_argument("--part", type=int, default=0)
    ap.add_argument("--parts", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1, help="numpy's seed (own noise)")
    ap.add_argument("--path-level", type=int, default=None,
                    help="run on tsblister's Brownian path instead, at dt = noise_dt/2^level")
    ap.add_argument("--times", type=float, nargs="+", help="save times (default: TIMES)")
    ap.add_argument("--target", type=float, default=0.4,
                    help="--dim 2: a_max dt of each noise interval's dt (--path-level: the "
                         "finest level)")
    ap.add_argument("--noise-dt", type=float, default=1e-6, help="the path's interval")
    ap.add_argument("--path-seed", type=int, default=2018, help="-blister_seed of the path")
    ap.add_argument("--out", default="out/em")
    ap.add_argument("--compare", nargs="+", metavar="PATH",
                    help="EM_DIR ENSEMBLE...: print the EM means beside the ensembles' "
                         "(tsblister outputs; with --path-level, paired)")
    args = ap.parse_args()
    if args.compare:
        compare(args.compare[0], args.compare[1:], args.path_level is not None)
    else:
        integrate(args)


if __name__ == "__main__":
    main()
