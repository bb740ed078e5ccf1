"""The Gibbs test of tests/test_gibbs.py for every noise scheme, with its table.

The Metropolis scheme runs as in the test; the TS schemes (-blister_noise_scheme implicit,
Crank-Nicolson with the frozen face noise; explicit, the post-step increment) run the same
flat periodic film through tsblister.steppers.ts, one realization after another, each
started from its own exact Gibbs sample. Prints per case the worst |z| of S(k) and of the
fractions below the 1%, 10% and 50% quantiles, S/exact of the longest wave, and the time.

    python bench/gibbs.py                       # all schemes, 1D cases
    python bench/gibbs.py --schemes metropolis --dims 1 2
    python bench/gibbs.py --ts-midpoint 3       # ts_midpoint's cases, dt scanned down
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import petsc4py  # noqa: E402

petsc4py.init([sys.argv[0]])

from test_gibbs import (CASES, TS_MIDPOINT, gaussian_rms, simulate, simulate_ts,  # noqa: E402
                        ts_midpoint_gibbs)
from tsblister.theory import gibbs_comparison, gibbs_samples  # noqa: E402


def ts_midpoint_scan(levels, realizations):
    """Each ts_midpoint case of tests/test_gibbs.py at dt, dt/4, ... (the same steps, so
    the same relaxation of the stiff modes per step and a shorter run): the table, and
    the largest dt that passes (worst |z| < 3 for S and the quantiles)."""
    print("| case | dt | a_max dt | t | refined steps | max abs z, S | max abs z, quantiles | "
          "S/exact range | pass | wall |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for case in TS_MIDPOINT:
        dim, bc, n, amplitude, dt, chains, steps, every, _ = case.values
        for level in range(levels):
            started = time.perf_counter()
            step = dt / 4 ** level
            try:
                out, _, _, stiffness, _, refined = ts_midpoint_gibbs(
                    dim, bc, n, amplitude, step, realizations or chains, steps, every)
            except Exception as err:  # a scheme that cannot finish is a result too
                print(f"| {case.id} | {step:.3g} | | | | failed: {str(err).splitlines()[0][:60]} "
                      f"| | | | {time.perf_counter() - started:.0f} s |", flush=True)
                continue
            zs, zq = np.abs(out["S_z"]).max(), np.abs(out["fraction_below_z"]).max()
            ok = zs < 3 and zq < 3
            print(f"| {case.id} | {step:.3g} | {stiffness:.3g} | {steps * step:.3g} | "
                  f"{refined:.0f} | {zs:.1f} | {zq:.1f} | {out['S_ratio'].min():.2f} to "
                  f"{out['S_ratio'].max():.2f} | {'yes' if ok else 'no'} | "
                  f"{time.perf_counter() - started:.0f} s |", flush=True)
            if ok:
                break


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--schemes", nargs="+", default=["metropolis", "implicit", "explicit"])
    ap.add_argument("--dims", nargs="+", type=int, default=[1])
    ap.add_argument("--realizations", type=int, default=None, help="override the test's count")
    ap.add_argument("--ts-midpoint", type=int, default=0, metavar="LEVELS",
                    help="scan the ts_midpoint cases over LEVELS dt (each 4 times smaller)")
    args = ap.parse_args()
    if args.ts_midpoint:
        ts_midpoint_scan(args.ts_midpoint, args.realizations)
        return
    print("| scheme | case | a_max dt | accepted | max abs z, S(k) | max abs z, quantiles | "
          "S/exact longest wave | wall |")
    print("|---|---|---|---|---|---|---|---|")
    for case in CASES:
        dim, n, N, dt, realizations, steps, every, _ = case.values
        if dim not in args.dims:
            continue
        realizations = args.realizations or realizations
        shape, spacing = (n,) * dim, (2.0 / n,) * dim
        reference, _ = gibbs_samples(shape, spacing, N, 1.0, 20000, np.random.default_rng(7))
        for scheme in args.schemes:
            started = time.perf_counter()
            try:
                if scheme == "metropolis":
                    films, accepted, _ = simulate(shape, spacing, N, dt, realizations, steps, 0,
                                                  every)
                else:
                    start, _ = gibbs_samples(shape, spacing, N, 1.0, realizations,
                                             np.random.default_rng(99))
                    films, _ = simulate_ts(scheme, shape, N, dt, start, steps, every)
                    accepted = float("nan")
            except Exception as err:  # a scheme that cannot finish is a result too
                print(f"| {scheme} | {case.id} | | | failed: {str(err).splitlines()[0][:80]} | "
                      f"| | {time.perf_counter() - started:.0f} s |", flush=True)
                continue
            out = gibbs_comparison(films, reference, spacing)
            print(f"| {scheme} | {case.id} (rms {gaussian_rms(shape, spacing, N):.2f}) | "
                  f"{(dim * 4 / spacing[0] ** 2) ** 3 * dt:.2g} | {accepted:.3f} | "
                  f"{np.abs(out['S_z']).max():.1f} | {np.abs(out['fraction_below_z']).max():.1f} | "
                  f"{out['S_ratio'][0]:.2f} | {time.perf_counter() - started:.0f} s |", flush=True)


if __name__ == "__main__":
    main()
