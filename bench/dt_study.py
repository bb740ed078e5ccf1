"""Convergence in dt on one Brownian path: options/n8.opts at dt, dt/2, dt/4, ... with
-blister_noise_dt fixed, so every run sees the same path (noise.face_normals).

Prints <R>(t) (or --quantity front, H, R_domain) at the chosen times with its standard error over the realizations, the
mean pathwise |R_dt - R_dt/2| (same realization, same path) with its standard error, the
exponent of <R> over [1e-4, 1e-3] with a jackknife 95% interval over the realizations, the
acceptance and the wall time of each run.

    python bench/dt_study.py --dt 1e-6 --levels 4 --realizations 40 --t-end 1e-3
"""

import argparse
import os
import sys
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from launch import tsblister  # noqa: E402
from tsblister.theory import ensemble_exponent  # noqa: E402


def run(dt, base, args, out):
    wall = tsblister(args.ranks, "-options_file", ROOT / args.options, "-blister_dt", repr(dt),
                     "-blister_noise_dt", repr(base), "-blister_t_end", repr(args.t_end),
                     "-blister_realizations", args.realizations, "-blister_nsave", 21,
                     "-blister_t_save_first", "1e-5", "-blister_snapshot_every", 0,
                     "-blister_quiet", "-blister_output", out, *args.extra)
    with h5py.File(out, "r") as f:
        e = f["ensemble"]
        steps = round(args.t_end / dt)
        rejected = e["rejections"][:, -1].sum() / (steps * args.realizations)
        return f["diagnostics/t"][:], e[args.quantity][:], 1 - rejected, wall


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--options", default="options/n8.opts")
    ap.add_argument("--dt", type=float, default=1e-6, help="coarsest dt (the path's interval)")
    ap.add_argument("--levels", type=int, default=4, help="dt, dt/2, ... dt/2^(levels-1)")
    ap.add_argument("--first-level", type=int, default=0,
                    help="start at dt/2^first-level (the path stays that of --dt)")
    ap.add_argument("--realizations", type=int, default=40)
    ap.add_argument("--t-end", type=float, default=1e-3)
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--out", default="out/dt_study")
    ap.add_argument("--quantity", default="R", choices=("R", "front", "H", "R_domain"),
                    help="the diagnostic compared (the blister region's R by default)")
    ap.add_argument("extra", nargs="*", help="more tsblister options (after --)")
    args = ap.parse_args()
    os.makedirs(ROOT / args.out, exist_ok=True)
    results = []
    for level in range(args.first_level, args.first_level + args.levels):
        dt = args.dt / 2 ** level
        results.append((dt,) + run(dt, args.dt, args, ROOT / args.out / f"dt{level}.h5"))
    t = results[0][1]
    marks = [i for i, ti in enumerate(t) if ti > 0 and any(abs(np.log10(ti / m)) < 0.02
                                                            for m in (1e-4, 3.16e-4, 1e-3))]
    m = args.realizations
    print(f"{args.options}, {m} realizations, one Brownian path per realization "
          f"(noise_dt = {args.dt:g}); +- is one standard error over the realizations\n")
    head = " | ".join(f"<R>({t[i]:.3g})" for i in marks)
    print(f"| dt | {head} | mean |R_dt - R_2dt| at {t[marks[-1]]:.3g} | exponent [1e-4, 1e-3] "
          f"(95%) | accepted | wall |")
    print("|" + "---|" * (len(marks) + 5))
    for k, (dt, t_run, R, acc, wall) in enumerate(results):  # saves round to each dt
        cells = " | ".join(f"{R[:, i].mean():.4f} ± {R[:, i].std(ddof=1) / np.sqrt(m):.4f}"
                           for i in marks)
        if k:
            d = np.abs(R[:, marks[-1]] - results[k - 1][2][:, marks[-1]])
            diff = f"{d.mean():.4f} ± {d.std(ddof=1) / np.sqrt(m):.4f}"
        else:
            diff = ""
        b, se = ensemble_exponent(t_run, R, 1e-4, 1e-3)
        ci = 1.96 * se
        print(f"| {dt:.4g} | {cells} | {diff} | {b:.3f} ± {ci:.3f} | {acc:.3f} | {wall:.0f} s |")
    print("\nThe change of <R> on halving dt, realization by realization (same path), mean ± SE:\n")
    print("| dt | " + " | ".join(f"at {t[i]:.3g}" for i in marks) + " |")
    print("|" + "---|" * (len(marks) + 1))
    for k in range(1, len(results)):
        fine, coarse = results[k][2], results[k - 1][2]
        cells = []
        for i in marks:
            d = fine[:, i] - coarse[:, i]
            se = d.std(ddof=1) / np.sqrt(m)
            ref = coarse[:, i].mean()
            cells.append(f"{d.mean():+.4f} ± {se:.4f} ({100 * d.mean() / ref:+.1f} ± "
                         f"{100 * se / ref:.1f}%)")
        print(f"| {results[k - 1][0]:.4g} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
