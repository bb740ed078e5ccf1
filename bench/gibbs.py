"""The Gibbs test of tests/test_gibbs.py for every noise scheme, with its table.

The Metropolis scheme runs as in the test; the TS schemes (-blister_noise_scheme implicit,
Crank-Nicolson with the frozen face noise; explicit, the post-step increment) run the same
flat periodic film through tsblister.simulation, one realization after another, each
started from its own exact Gibbs sample. Prints per case the worst |z| of S(k) and of the
fractions below the 1%, 10% and 50% quantiles, S/exact of the longest wave, and the time.

    python bench/gibbs.py                       # all schemes, 1D cases
    python bench/gibbs.py --schemes metropolis --dims 1 2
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
from petsc4py import PETSc  # noqa: E402

from test_gibbs import CASES, gaussian_rms, simulate  # noqa: E402
from tsblister.options import read_options  # noqa: E402
from tsblister.simulation import Simulation  # noqa: E402
from tsblister.theory import gibbs_comparison, gibbs_samples  # noqa: E402


def simulate_ts(scheme, shape, spacing, N, dt, realizations, steps, every):
    """Films of the TS scheme, realization by realization, from exact starting films."""
    opts = PETSc.Options()
    opts["da_grid_x"] = shape[-1]
    if len(shape) == 2:
        opts["da_grid_y"] = shape[0]
    values = {"dim": len(shape), "bc": "periodic", "ic": "flat", "N": N, "dt": dt,
              "noise_scheme": scheme, "t_end": steps * dt, "save": "linear",
              "nsave": steps // every, "quiet": 1}
    sim = Simulation(PETSc.COMM_SELF, read_options({f"blister_{k}": str(v)
                                                     for k, v in values.items()}))
    start, _ = gibbs_samples(shape, spacing, N, 1.0, realizations, np.random.default_rng(99))
    films = []
    for k in range(realizations):
        original = sim.problem.initial_height
        sim.problem.initial_height = lambda k=k: start[k]
        try:
            tracker = sim.run(k, progress=False)
        finally:
            sim.problem.initial_height = original
        films.append(np.array(tracker.snapshots["h"][1:]))
    return np.array(films), float("nan"), None


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--schemes", nargs="+", default=["metropolis", "implicit", "explicit"])
    ap.add_argument("--dims", nargs="+", type=int, default=[1])
    ap.add_argument("--realizations", type=int, default=None, help="override the test's count")
    args = ap.parse_args()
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
                    films, accepted, _ = simulate_ts(scheme, shape, spacing, N, dt,
                                                     realizations, steps, every)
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
