"""An independent reference for the noisy 1D runs: plain Euler-Maruyama on the discrete SDE
of options/n8.opts, written from the equations alone (no tsblister stepper code), at a dt
below the explicit limit of the stiffest mode, against the project's ensembles.

    dh = G^T [-(m/dV) G grad E + kT (m_b - m_a)/(dx dV)] dt + sqrt(2 kT dt / dV) G^T (sqrt(m) xi)

on the free nodes of a pinned grid (both ends fixed, psi = 0 there, no flux through the
faces to the fixed nodes), E = dV sum psi^2/2, psi = lap h, m the entropy face mobility
2 a^2 b^2/(a + b) of the face's lower and upper node a, b and kT = N^2/2. EM's weak error
is O(dt), largest in the stiffest modes (the variance of a mode with rate a is 1/(1 - a dt/2)
of the exact one), so two dt are run and compared. With --path-level, xi is tsblister's
Brownian path (noise.face_normals' Philox keys and bridge) at dt = noise_dt/2^level, so
each realization pairs with the ensembles' realization of the same number; without, numpy
draws its own. The heights at the save times go through tsblister.diagnostics (the
measurement, not the dynamics).

    python bench/em_reference.py --path-level 12 --members 160 --part 0 --parts 2 --out out/em/path12
    python bench/em_reference.py --path-level 12 --members 160 --part 1 --parts 2 --out out/em/path12
    python bench/em_reference.py --path-level 12 --compare out/em/path12 out/dt_study/dt2.h5 ...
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
def _normal(f, key, r, k0, k1):
    """noise.standard_normals(pair=False) of counter (lower node f + 1, key, realization r)."""
    mask = np.uint64(0xFFFFFFFF)
    key = np.uint64(key)
    w0, w1, _, _ = _philox(np.uint64(f + 1), key & mask, (key >> np.uint64(32)) & mask, r,
                           k0, k1, 10)
    u1 = (np.float64(w0) + 0.5) / 2.0 ** 32
    u2 = (np.float64(w1) + 0.5) / 2.0 ** 32
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


@njit(cache=True)
def path_interval(seed, realization, interval, level, faces, z, inc):
    """The Brownian path of tsblister's schemes (noise.face_normals: Philox keyed by
    (interval, level, position), the bridge halving level by level) over one noise
    interval at bridge level `level`: z[p, f] = W_f(sub-interval p)/sqrt(its length) for
    the faces whose lower nodes are 1, ..., faces (a pinned 1D grid). inc: scratch of the
    same shape."""
    mask = np.uint64(0xFFFFFFFF)
    k0, k1 = np.uint64(seed) & mask, (np.uint64(seed) >> np.uint64(32)) & mask
    r = np.uint64(realization)
    for f in range(faces):
        inc[0, f] = _normal(f, interval + 1, r, k0, k1)
    for lev in range(1, level + 1):
        for parent in range((1 << lev) // 2 - 1, -1, -1):  # downwards: inc[parent] is unread
            key = np.uint64(interval + 1) | (np.uint64((lev << 24) | parent) << np.uint64(32))
            half = 0.5 * 2.0 ** (-(lev - 1) / 2)
            for f in range(faces):
                draw = _normal(f, key, r, k0, k1)
                up = 0.5 * inc[parent, f]
                inc[2 * parent, f] = up + half * draw
                inc[2 * parent + 1, f] = up - half * draw
    scale = 2.0 ** (level / 2)
    for pos in range(1 << level):
        for f in range(faces):
            z[pos, f] = inc[pos, f] * scale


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
        a, b = h[f], h[f + 1]
        s = a + b
        m = 2.0 * a * a * b * b / s
        m_a = 2.0 * a * b * b * (a + 2.0 * b) / (s * s)
        m_b = 2.0 * a * a * b * (b + 2.0 * a) / (s * s)
        flux = m * (p[f + 1] - p[f]) / dx - kT * (m_b - m_a) / (dx * dx)
        q[f] = dt * flux / dx + amp * np.sqrt(max(m, 0.0)) * xi[f - 1]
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
def member_on_path(h, dx, kT, noise_dt, level, intervals, marks, seed, realization, out,
                   orientation=1.0):
    """`member` on tsblister's Brownian path of realization `realization` (noise_dt, at
    bridge level `level`: dt = noise_dt/2^level), so that it pairs with the schemes' runs
    of that realization. The schemes' face move carries mass from a face's lower node to
    its upper one along the path's normals (orientation -1: the mirror path, for tests)."""
    n = h.size
    sub = 1 << level
    dt = noise_dt / sub
    psi, p, q = np.zeros(n), np.zeros(n), np.zeros(n - 1)
    z, scratch = np.zeros((sub, n - 3)), np.zeros((sub, n - 3))
    amp = -orientation * np.sqrt(2.0 * kT * dt / dx) / dx
    bad, k = 0, 0
    for interval in range(intervals + 1):
        if interval < intervals:
            path_interval(seed, realization, interval, level, n - 3, z, scratch)
        for pos in range(sub):
            step = interval * sub + pos
            while k < marks.size and marks[k] == step:
                out[k, :] = h
                k += 1
            if interval == intervals:
                return bad
            bad += not _step(h, dx, dt, kT, amp, z[pos], psi, p, q)
    return bad


def integrate(args):
    L, nx, eps, N = 1.0, 41, 0.01, 8.0
    x = np.linspace(-L, L, nx)
    dx = x[1] - x[0]
    h0 = eps + 1.0 - np.tanh(50.0 * x * x)
    if args.path_level is not None:
        args.dt = args.noise_dt / 2 ** args.path_level
    steps = int(round(args.t_end / args.dt))
    marks = np.array([round(t / args.dt) for t in TIMES if t <= args.t_end * (1 + 1e-9)])
    mine = np.arange(args.part, args.members, args.parts)
    out = np.zeros((len(mine), marks.size, nx))
    bad = np.zeros(len(mine), dtype=np.int64)
    start = time.perf_counter()
    for j, r in enumerate(mine):
        h = h0.copy()
        if args.path_level is None:
            bad[j] = member(h, dx, args.dt, 0.5 * N * N, steps, marks, args.seed + int(r),
                            out[j])
        else:
            bad[j] = member_on_path(h, dx, 0.5 * N * N, args.noise_dt, args.path_level,
                                    int(round(args.t_end / args.noise_dt)), marks,
                                    args.path_seed, int(r), out[j])
        if j == 0:
            print(f"part {args.part}: one member in {time.perf_counter() - start:.0f} s",
                  flush=True)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    with h5py.File(Path(args.out) / f"part{args.part}.h5", "w") as f:
        f["h"], f["t"], f["realization"], f["nonpositive_steps"] = (
            out, marks * args.dt, mine, bad)
        f.attrs["dt"], f.attrs["wall"] = args.dt, time.perf_counter() - start


def diagnose(h):
    d = Diagnostics((h.shape[-1],), (2.0 / (h.shape[-1] - 1),), 1.0, False, 0.01)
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
    for k, tk in enumerate(t0):
        if tk <= 0 or min(abs(np.log(tk / m)) for m in TIMES) > 0.01:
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
    ap.add_argument("--dt", type=float, default=1e-10)
    ap.add_argument("--t-end", type=float, default=1e-3)
    ap.add_argument("--members", type=int, default=160)
    ap.add_argument("--part", type=int, default=0)
    ap.add_argument("--parts", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1, help="numpy's seed (own noise)")
    ap.add_argument("--path-level", type=int, default=None,
                    help="run on tsblister's Brownian path instead, at dt = noise_dt/2^level")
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
