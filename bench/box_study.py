"""The box and the contour of the blister diagnostics (docs/reproduction.md, "The blister,
not the film or the box"): options/n8.opts on [-L, L] at the same dx for each L, and again
on the first box with other contours (the same paths: the diagnostics do not act on the
dynamics).

Prints, per box, the smallest wall gap over every row and member and how often the region
has several pieces; <R>, <front>, <H> and <R_domain> at 1e-4, 1e-3 and 1e-2 for the first
two boxes with z = difference / its standard error (independent ensembles); and the change
of R and the front with the contour, realization by realization, with their exponents at
each contour (95% jackknife intervals).

    python bench/box_study.py --boxes 3 4.5 --realizations 40 --contours 2 5 --contour-realizations 16
    python bench/box_study.py --dx 0.025 --contours --out out/box_study025 -- -blister_dt 6.25e-8 \
        -blister_nsave 41  # the campaign's saves: its out/campaign/fig35_N8.h5 may be L3.h5
"""

import argparse
import os
import sys

import h5py
import numpy as np
from dx_study import reached, same_saves
from launch import ROOT, tsblister

sys.path.insert(0, str(ROOT))
from tsblister.theory import ensemble_exponent  # noqa: E402

TIMES = (1e-4, 1e-3, 1e-2)


def run(out, args, L, *extra):
    if not out.exists():
        tsblister(args.ranks, "-options_file", ROOT / "options/n8.opts", "-blister_L", repr(L),
                  "-da_grid_x", int(round(2 * L / args.dx)) + 1, "-blister_quiet",
                  "-blister_output", out, *extra, *args.extra)
    with h5py.File(out, "r") as f:
        e, dt = f["ensemble"], float(f["parameters"].attrs["dt"])
        return f["diagnostics/t"][:], dt, {k: e[k][:] for k in ("R", "front", "H", "R_domain",
                                                                "wall_gap", "pieces")}


def row(t, target):
    return int(np.argmin(np.abs(np.log(np.maximum(t, 1e-30) / target))))


def mean_se(v):
    return v.mean(), v.std(ddof=1) / np.sqrt(len(v))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--boxes", type=float, nargs="+", default=[3.0, 4.5], help="half-widths L")
    ap.add_argument("--dx", type=float, default=0.05)
    ap.add_argument("--realizations", type=int, default=40)
    ap.add_argument("--contours", type=float, nargs="*", default=[2.0, 5.0])
    ap.add_argument("--contour-realizations", type=int, default=16)
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--out", default="out/box_study", help="outputs (kept: a rerun reads them)")
    ap.add_argument("extra", nargs="*", help="more tsblister options for every run (after --)")
    args = ap.parse_args()
    out = ROOT / args.out
    os.makedirs(out, exist_ok=True)
    boxes, saves = {}, {}
    print("| box | realizations | smallest wall gap | rows with pieces > 1 (t >= 1e-4) |")
    print("|---|---|---|---|")
    for L in args.boxes:
        t, dt, d = run(out / f"L{L:g}.h5", args, L, "-blister_realizations",
                       str(args.realizations))
        boxes[L], saves[L] = d, (t, dt)
        print(f"| [-{L:g}, {L:g}] | {len(d['R'])} | {d['wall_gap'].min():.3f} | "
              f"{np.mean(d['pieces'][:, t >= 1e-4] > 1):.3f} |")
    if len(args.boxes) > 1:
        a, b = (boxes[L] for L in args.boxes[:2])
        (ta, dta), (tb, dtb) = (saves[L] for L in args.boxes[:2])
        if not same_saves(ta, tb, max(dta, dtb)):
            raise SystemExit("box_study: the two boxes' outputs have other saves")
        print(f"\n| t | quantity | L = {args.boxes[0]:g} | L = {args.boxes[1]:g} | z |")
        print("|---|---|---|---|---|")
        for target in TIMES:
            i = row(t, target)
            for k in ("R", "front", "H", "R_domain"):
                (ma, sa), (mb, sb) = mean_se(a[k][:, i]), mean_se(b[k][:, i])
                print(f"| {t[i]:.3g} | <{k}> | {ma:.4f} ± {sa:.4f} | {mb:.4f} ± {sb:.4f} | "
                      f"{(mb - ma) / np.hypot(sa, sb):+.2f} |")
    if args.contours:
        L, m = args.boxes[0], args.contour_realizations
        base = {k: v[:m] for k, v in boxes[L].items()}
        print(f"\nThe contour on [-{L:g}, {L:g}], the first {m} realizations (the same paths); "
              "change against contour 3, realization by realization, mean ± SE:\n")
        print("| t | contour | R | front | rows with pieces > 1 |")
        print("|---|---|---|---|---|")
        regions = {3.0: base}
        for c in args.contours:
            _, _, d = run(out / f"L{L:g}_c{c:g}.h5", args, L, "-blister_realizations", str(m),
                       "-blister_contour", repr(c))
            if not np.array_equal(d["H"], base["H"]):
                raise SystemExit("the contour runs are not on the same paths (H differs)")
            for target in TIMES:
                i = row(t, target)
                cells = []
                for k in ("R", "front"):
                    mr, sr = mean_se(d[k][:, i] / base[k][:, i] - 1)
                    cells.append(f"{100 * mr:+.1f} ± {100 * sr:.1f}%")
                print(f"| {t[i]:.3g} | {c:g} | {cells[0]} | {cells[1]} | "
                      f"{np.mean(d['pieces'][:, i] > 1):.2f} |")
            regions[c] = d
        windows = [w for w in zip(TIMES, TIMES[1:]) if reached(t, w[1])]
        print("\n| contour | " + " | ".join(f"{k} [{lo:g}, {hi:g}] (95%)" for k in ("R", "front")
                                           for lo, hi in windows) + " |")
        print("|---|" + "---|" * 2 * len(windows))
        for c in sorted(regions):
            fits = [ensemble_exponent(t, regions[c][k], lo, hi) for k in ("R", "front")
                    for lo, hi in windows]
            print(f"| {c:g} | " + " | ".join(f"{b:.3f} ± {1.96 * se:.3f}" for b, se in fits)
                  + " |")


if __name__ == "__main__":
    main()
