"""Convergence in dt on one Brownian path: options/n8.opts at dt, dt/2, dt/4, ... with
-blister_noise_dt fixed, so every run sees the same path (noise.face_normals).

Prints, for each --quantity (R by default; front, H, R_domain, R_excess), its mean at the
decades and half-decades from 1e-4 to t_end with its standard error over the realizations,
the mean pathwise |q_dt - q_dt/2| (same realization, same path) with its standard error,
the exponents over [1e-4, 1e-3] and [1e-3, 1e-2] (where the run reaches them) with
jackknife 95% intervals over the realizations, the acceptance and the wall time of each
run.

    python bench/dt_study.py --dt 1e-6 --levels 4 --realizations 40 --t-end 1e-3
    python bench/dt_study.py --dt 1e-6 --first-level 3 --levels 2 --realizations 160 80 \
        --reuse ...    # a finer level on the first 80 of a kept level's 160 paths
"""

import argparse
import os
import sys
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from dx_study import reached, same_saves  # noqa: E402
from launch import tsblister  # noqa: E402
from tsblister.theory import ensemble_exponent  # noqa: E402


def run(dt, base, count, args, out):
    """One level: run it (or, with --reuse, read its output) and return the saves, the
    quantities per realization, the realizations' indices, the acceptance and the wall."""
    wall = float("nan")
    if not (args.reuse and out.exists()):
        wall = tsblister(args.ranks, "-options_file", ROOT / args.options, "-blister_dt",
                         repr(dt), "-blister_noise_dt", repr(base), "-blister_t_end",
                         repr(args.t_end), "-blister_realizations", count,
                         "-blister_nsave", 21, "-blister_t_save_first", "1e-5",
                         "-blister_snapshot_every", 0,
                         "-blister_quiet", "-blister_output", out, *args.extra)
    with h5py.File(out, "r") as f:
        e, p, t = f["ensemble"], f["parameters"].attrs, f["diagnostics/t"][:]
        ran = tuple(float(p[k]) for k in ("dt", "noise_dt", "t_end"))
        if ran != (dt, base, args.t_end):
            sys.exit(f"dt_study: {out} ran dt = {ran[0]:g} on the path of {ran[1]:g} to "
                     f"{ran[2]:g}, not {dt:g} on {base:g} to {args.t_end:g} (not --reuse)")
        steps = round(t[-1] / dt)
        rejected = e["rejections"][:, -1].sum() / (steps * len(e["rejections"]))
        return (t, {q: e[q][:] for q in args.quantity},
                e["realization"][:], 1 - rejected, wall)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--options", default="options/n8.opts")
    ap.add_argument("--dt", type=float, default=1e-6, help="coarsest dt (the path's interval)")
    ap.add_argument("--levels", type=int, default=4, help="dt, dt/2, ... dt/2^(levels-1)")
    ap.add_argument("--first-level", type=int, default=0,
                    help="start at dt/2^first-level (the path stays that of --dt)")
    ap.add_argument("--realizations", type=int, nargs="+", default=[40],
                    help="realizations, one count for every level or one a level; levels "
                         "are compared on the realizations they share (the same paths)")
    ap.add_argument("--t-end", type=float, default=1e-3)
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--out", default="out/dt_study")
    ap.add_argument("--quantity", nargs="+", default=["R"],
                    choices=("R", "front", "H", "R_domain", "R_excess"),
                    help="the diagnostics compared (the blister region's R by default)")
    ap.add_argument("--reuse", action="store_true",
                    help="read the outputs that --out already holds instead of rerunning them")
    ap.add_argument("extra", nargs="*", help="more tsblister options (after --)")
    args = ap.parse_args()
    counts = args.realizations * args.levels if len(args.realizations) == 1 \
        else args.realizations
    if len(counts) != args.levels:
        ap.error(f"--realizations: one count, or one for each of the {args.levels} levels")
    os.makedirs(ROOT / args.out, exist_ok=True)
    results = []
    for k, level in enumerate(range(args.first_level, args.first_level + args.levels)):
        dt = args.dt / 2 ** level
        out = ROOT / args.out / f"dt{level}.h5"
        results.append((dt,) + run(dt, args.dt, counts[k], args, out))
        t, first = results[-1][1], results[0]
        if not same_saves(t, first[1], first[0]):
            sys.exit(f"dt_study: {out}'s saves are not those of level {args.first_level} "
                     "(a kept level of another --t-end or -blister_nsave; not --reuse)")
    for q in args.quantity:
        table(q, results, args)


def shared(fine, coarse, q):
    """q of two levels on the realizations both ran (the same paths), in one order."""
    ids, i, j = np.intersect1d(fine[3], coarse[3], return_indices=True)
    if not len(ids):
        sys.exit("dt_study: two levels share no realization")
    return fine[2][q][i], coarse[2][q][j]


def table(q, results, args):
    """The tables of one quantity q over the runs."""
    t = results[0][1]
    saved = np.log10(np.where(t > 0, t, np.nan))  # the save nearest each half-decade
    marks = sorted({int(np.nanargmin(np.abs(saved - np.log10(m))))
                    for m in (1e-4, 3.16e-4, 1e-3, 3.16e-3, 1e-2) if t[1] <= m and reached(t, m)})
    windows = [(lo, hi) for lo, hi in ((1e-4, 1e-3), (1e-3, 1e-2)) if reached(t, hi)]
    counts = sorted({len(r[3]) for r in results})
    print(f"\n{q}: {args.options} {' '.join(args.extra)}, {' or '.join(map(str, counts))} "
          f"realizations, one Brownian path per realization (noise_dt = {args.dt:g}); +- is "
          f"one standard error over the realizations; levels are compared on the "
          f"realizations they share\n")
    head = " | ".join(f"<{q}>({t[i]:.3g})" for i in marks)
    fits = "".join(f"exponent [{lo:g}, {hi:g}] (95%) | " for lo, hi in windows)
    print(f"| dt | realizations | {head} | mean |{q}_dt - {q}_2dt| at {t[marks[-1]]:.3g} | "
          f"{fits}accepted | wall |")
    print("|" + "---|" * (len(marks) + len(windows) + 5))
    for k, (dt, t_run, values, ids, acc, wall) in enumerate(results):  # saves round to dt
        R, m = values[q], len(ids)
        cells = " | ".join(f"{R[:, i].mean():.4f} ± {R[:, i].std(ddof=1) / np.sqrt(m):.4f}"
                           for i in marks)
        if k:
            fine, coarse = shared(results[k], results[k - 1], q)
            d = np.abs(fine[:, marks[-1]] - coarse[:, marks[-1]])
            diff = f"{d.mean():.4f} ± {d.std(ddof=1) / np.sqrt(len(d)):.4f}"
        else:
            diff = ""
        exps = []
        for lo, hi in windows:
            b, se = ensemble_exponent(t_run, R, lo, hi)
            exps.append(f"{b:.3f} ± {1.96 * se:.3f}")
        fitted = "".join(f"{e} | " for e in exps)
        print(f"| {dt:.4g} | {m} | {cells} | {diff} | {fitted}{acc:.3f} | {wall:.0f} s |"
              .replace("| nan s |", "| (kept) |"))
    if len(results) < 2:
        return
    print(f"\nThe change of <{q}> on halving dt, realization by realization (same path), "
          "mean ± SE:\n")
    print("| dt | pairs | " + " | ".join(f"at {t[i]:.3g}" for i in marks) + " |")
    print("|" + "---|" * (len(marks) + 2))
    for k in range(1, len(results)):
        fine, coarse = shared(results[k], results[k - 1], q)
        cells = []
        for i in marks:
            d = fine[:, i] - coarse[:, i]
            se = d.std(ddof=1) / np.sqrt(len(d))
            ref = coarse[:, i].mean()
            cells.append(f"{d.mean():+.4f} ± {se:.4f} ({100 * d.mean() / ref:+.1f} ± "
                         f"{100 * se / ref:.1f}%)")
        print(f"| {results[k - 1][0]:.4g} | {len(fine)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
