"""ts_midpoint's move without PETSc, for ensembles a TS run would take ten times longer over
(docs/noise.md, "Why ts_midpoint does not converge to the exact scheme"): the unadjusted
implicit midpoint of options/n8.opts (noise and mobility at the stage, half the Ito drift
there) on the batched schemes' Brownian path, run by the exact midpoint scheme's compiled
Newton without its accept/reject. It is ts_midpoint's move to solver tolerance (its 160
realizations reproduce bench/cross_check.py's ts_midpoint to the digit). A step whose
Newton fails or leaves h <= 0 is redone as two half steps of the same path (the bridge), as
ts_midpoint does. Output: the heights at the save times in bench/em_reference.py's format,
so that its --compare pairs them with the ensembles and the Euler-Maruyama reference.

    python bench/unadjusted_midpoint.py --dt 2.5e-7 --members 160 --out out/um/dt2.5e-7
"""

import argparse
import sys
import time
from pathlib import Path

import h5py
import numpy as np
from petsc4py import PETSc

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tsblister.noise import face_normals  # noqa: E402
from tsblister.options import read_petsc_options  # noqa: E402
from tsblister.steppers import midpoint as mp  # noqa: E402
from tsblister.steppers.batched import BatchedStepper  # noqa: E402

from em_reference import TIMES  # noqa: E402


class Unadjusted:
    """The unadjusted step of options/n8.opts (dt, N) on the exact scheme's kernels."""

    def __init__(self, dt, N=None, extra=()):
        opts = PETSc.Options()  # PETSc reads the options file, as for a run
        opts.insertString(f"-options_file {Path(__file__).resolve().parents[1]}/options/n8.opts")
        opts["blister_dt"] = repr(dt)
        if N is not None:
            opts["blister_N"] = repr(N)
        opts.insertString(" ".join(extra))
        self.params = read_petsc_options(opts)
        self.stepper = BatchedStepper(PETSc.COMM_SELF, self.params)
        self.fixed, self.s, self.flags, self.band, self.steps, self.tol = \
            self.stepper.scheme._constants()
        self.dt = dt
        n = self.stepper.lattice.n
        F = n - 1
        self.buffers = [np.empty(n) for _ in range(3)] + [np.empty(F)] + \
            [np.empty((6, F)), np.empty((F, mp.WIDTH)), np.empty(F, np.int64), np.empty(F)]
        self.refined = 0

    def move(self, h, xi, dt):
        """y from h under normals xi over dt, or None (Newton failed or y <= 0)."""
        s = self.s.copy()
        s[1] = dt
        F = h.size - 1
        w = np.zeros(F)
        hb, eg, psi, x, parts, ab, piv, step = self.buffers
        ok = mp.newton(h, xi, w, self.fixed, s, self.flags, self.band, self.steps, self.tol,
                       hb, eg, psi, x, parts, ab, piv, step)
        if not ok:
            return None
        y = np.empty_like(h)
        mp._gt(w, y)
        y = h + y / s[0]
        return y if (y > 0).all() else None

    def advance(self, h, r, interval, level, position, dt, depth=0):
        """h after sub-interval `position` of `level` of the path of realization r, refined
        on the bridge where the move fails."""
        lat, seed = self.stepper.lattice, self.params["seed"]
        xi = face_normals(seed, np.array([r]), interval, level, position, lat.lo,
                          lat.component)[0]
        y = self.move(h, xi, dt)
        if y is not None:
            return y
        if depth >= 12:
            raise RuntimeError(f"refined 12 times at interval {interval}")
        self.refined += 1
        h = self.advance(h, r, interval, level + 1, 2 * position, dt / 2, depth + 1)
        return self.advance(h, r, interval, level + 1, 2 * position + 1, dt / 2, depth + 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, default=2.5e-7)
    ap.add_argument("--t-end", type=float, default=1e-3)
    ap.add_argument("--N", type=float, default=None, help="instead of options/n8.opts' 8")
    ap.add_argument("--members", type=int, default=160)
    ap.add_argument("--part", type=int, default=0)
    ap.add_argument("--parts", type=int, default=1)
    ap.add_argument("--out", default="out/fm")
    ap.add_argument("extra", nargs="*", help="more tsblister options (after --)")
    args = ap.parse_args()
    proto = Unadjusted(args.dt, args.N, args.extra)
    st = proto.stepper
    level, mask = st.level, (1 << st.level) - 1
    steps = int(round(args.t_end / args.dt))
    marks = [round(t / args.dt) for t in TIMES if t <= args.t_end * (1 + 1e-9)]
    mine = np.arange(args.part, args.members, args.parts)
    out = np.zeros((len(mine), len(marks), st.h_start.size))
    start = time.perf_counter()
    for j, r in enumerate(mine):
        h = st.h_start[st.lattice.free].copy()
        for n in range(steps + 1):
            if n in marks:
                full = st.h_start.copy()
                full[st.lattice.free] = h
                out[j, marks.index(n)] = full
            if n == steps:
                break
            h = proto.advance(h, int(r), n >> level, level, n & mask, args.dt)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    with h5py.File(Path(args.out) / f"part{args.part}.h5", "w") as f:
        f["h"], f["t"], f["realization"] = out, np.array(marks) * args.dt, mine
        f["nonpositive_steps"] = np.zeros(len(mine), dtype=np.int64)
        f.attrs["refined"], f.attrs["wall"] = proto.refined, time.perf_counter() - start
    print(f"{len(mine)} members, {proto.refined} refined steps, "
          f"{time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
