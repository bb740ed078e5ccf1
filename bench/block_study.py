"""The midpoint scheme in blocks (-blister_block_size) against the whole-film move, on one
Brownian path per realization (docs/noise.md, "Blocks"): each (faces of a block, dt) is
run on the same realizations, and each is compared realization by realization with the
whole film (0) at the finest dt, in % of its mean, ± one SE over the realizations.

    python bench/block_study.py --blocks 0 10 --dt 2.5e-7 1.25e-7 6.25e-8 --realizations 320
    python bench/block_study.py --blocks 0 40 --dt 1.25e-7 6.25e-8 3.125e-8 --realizations 40 \
        --out out/blocks481 -- -blister_L 3 -da_grid_x 481
"""

import argparse
import os

import h5py
import numpy as np
from launch import ROOT, tsblister

QUANTITIES = ("R", "front", "H")


def run(path, block, dt, args):
    """One ensemble, unless kept from an earlier run; its wall time (nan if kept)."""
    if path.exists():
        return float("nan")
    return tsblister(args.ranks, "-options_file", ROOT / args.options, "-blister_realizations",
                     args.realizations, "-blister_t_end", repr(args.t_end), "-blister_dt",
                     repr(dt), "-blister_block_size", block, "-blister_quiet",
                     "-blister_output", path, *args.extra)


def load(path):
    with h5py.File(path, "r") as f:
        e = f["ensemble"]
        return (f["diagnostics/t"][:], {q: e[q][:] for q in QUANTITIES},
                e["rejections"][:, -1].sum() / e["moves"][:, -1].sum())


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--options", default="options/n8.opts")
    ap.add_argument("--cases", nargs="+", default=["0:2.5e-7", "10:2.5e-7"],
                    help="BLOCK_SIZE:DT each (0: the whole film in one move)")
    ap.add_argument("--reference", default=None,
                    help="BLOCK_SIZE:DT of the reference (default: the first case)")
    ap.add_argument("--realizations", type=int, default=320)
    ap.add_argument("--t-end", type=float, default=1e-3)
    ap.add_argument("--times", type=float, nargs="+", default=[1e-5, 1e-4, 3.16e-4, 1e-3])
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--out", default="out/blocks", help="outputs (kept: a rerun reads them)")
    ap.add_argument("extra", nargs="*", help="more tsblister options for every run (after --)")
    args = ap.parse_args()
    out = ROOT / args.out
    os.makedirs(out, exist_ok=True)
    cases = [(int(c.split(":")[0]), float(c.split(":")[1])) for c in args.cases]
    files, walls = {}, {}
    for b, dt in cases:
        files[b, dt] = out / f"block{b}_dt{dt:g}.h5"
        walls[b, dt] = run(files[b, dt], b, dt, args)
    ref_case = cases[0] if args.reference is None else \
        (int(args.reference.split(":")[0]), float(args.reference.split(":")[1]))
    t, ref, _ = load(files[ref_case])
    rows = [np.argmin(abs(t - T)) for T in args.times]
    print(f"{args.realizations} realizations; each case minus block size {ref_case[0]} at dt "
          f"{ref_case[1]:g}, "
          f"realization by realization, in % of its mean, ± one SE over the realizations")
    print("| block size | dt | rejected | wall | " + " | ".join(
        f"<{q}>({t[i]:.3g})" for q in QUANTITIES for i in rows) + " |")
    print("|---" * (4 + len(QUANTITIES) * len(rows)) + "|")
    for case in cases:
        _, got, rejected = load(files[case])
        cells = []
        for q in QUANTITIES:
            for i in rows:
                if case == ref_case:
                    cells.append(f"{ref[q][:, i].mean():.4f} ± "
                                 f"{ref[q][:, i].std(ddof=1) / np.sqrt(len(ref[q])):.4f}")
                    continue
                d = 100 * (got[q][:, i] - ref[q][:, i]) / ref[q][:, i].mean()
                cells.append(f"{d.mean():+.2f} ± {d.std(ddof=1) / np.sqrt(d.size):.2f}")
        print(f"| {case[0]} | {case[1]:g} | {100 * rejected:.2f}% | {walls[case]:.0f} s | "
              + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
