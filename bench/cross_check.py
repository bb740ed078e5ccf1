"""ts_midpoint against the exact midpoint scheme on one Brownian path per realization
(docs/noise.md, "The 1D cross-check"): options/n8.opts run by both, then <R>, <front> and
<H> of each with its standard error, and the difference realization by realization.

    python bench/cross_check.py --realizations 160 --t-end 1e-3
    python bench/cross_check.py --realizations 80 --out out/cross_check_N4 -- -blister_N 4
"""

import argparse
import os

import h5py
import numpy as np
from launch import ROOT, tsblister


def run(out, args, *extra):
    if out.exists():  # kept from an earlier run: read, not rerun
        return float("nan")
    return tsblister(args.ranks, "-options_file", ROOT / args.options, "-blister_realizations",
                     args.realizations, "-blister_t_end", repr(args.t_end), "-blister_quiet",
                     "-blister_output", out, *args.extra, *extra)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--options", default="options/n8.opts")
    ap.add_argument("--realizations", type=int, default=160)
    ap.add_argument("--t-end", type=float, default=1e-3)
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--out", default="out/cross_check", help="outputs (kept: a rerun reads them)")
    ap.add_argument("extra", nargs="*", help="more tsblister options for both (after --)")
    args = ap.parse_args()
    out = ROOT / args.out
    os.makedirs(out, exist_ok=True)
    walls = [run(out / "exact.h5", args),
             run(out / "ts.h5", args, "-blister_noise_scheme", "ts_midpoint",
                 "-blister_ensemble_groups", str(args.ranks))]
    with h5py.File(out / "exact.h5", "r") as fa, h5py.File(out / "ts.h5", "r") as fb:
        a, b, t = fa["ensemble"], fb["ensemble"], fa["diagnostics/t"][:]
        M = a["R"].shape[0]
        print(f"{args.options} {' '.join(args.extra)}, {M} realizations on the same paths; "
              "exact midpoint "
              f"{walls[0]:.0f} s (rejected steps {a['rejections'][:, -1].sum():.0f}), "
              f"ts_midpoint {walls[1]:.0f} s (refined steps {b['snes_failures'][:, -1].sum():.0f})\n")
        print("| t | quantity | exact midpoint | ts_midpoint | paired difference | relative |")
        print("|---|---|---|---|---|---|")
        for target in (1e-5, 1e-4, 1e-3, 1e-2):
            if target > args.t_end * (1 + 1e-9):
                continue
            i = int(np.argmin(np.abs(np.log(np.maximum(t, 1e-30) / target))))
            for k in ("R", "front", "H"):
                x, y = a[k][:, i], b[k][:, i]
                d, se = y - x, (y - x).std(ddof=1) / np.sqrt(M)
                print(f"| {t[i]:.3g} | <{k}> | {x.mean():.4f} ± {x.std(ddof=1) / np.sqrt(M):.4f} | "
                      f"{y.mean():.4f} ± {y.std(ddof=1) / np.sqrt(M):.4f} | {d.mean():+.4f} ± "
                      f"{se:.4f} | {100 * d.mean() / x.mean():+.2f} ± {100 * se / x.mean():.2f}% |")


if __name__ == "__main__":
    main()
