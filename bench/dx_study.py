"""Spreading against dx: ensemble outputs at different grids (each at its own dt), read and
compared. The ensembles are independent (a grid's faces draw their own Brownian path), so
a difference's standard error combines both.

Prints, for each file: dx, dt, realizations, the rejected fraction, <R>, <front>, <H> and
<R_excess> at the saves nearest 1e-4, 1e-3 and 1e-2 (mean ± SE over the realizations),
their exponents over [1e-4, 1e-3] and [1e-3, 1e-2] (95% jackknife intervals), and each
value's change against the first file (± the combined SE); a time or window that a
shorter run does not reach is left blank, and so is a change at a time the first file
does not reach. A change is taken at one save time: where the two files' saves nearest a
time differ (another -blister_nsave or -blister_t_save_first), the cell names both times
and gives no change (R grows about 5% between saves 19% apart). An argument may join
outputs of one grid, dt and saves with "+": their realizations, which must differ, make
one ensemble, so a study can grow by runs of -blister_realization_first.

    python bench/dx_study.py out/dx_study/dx05/dt3.h5 out/dx_study/dx025/dt4.h5
    python bench/dx_study.py out/dx_study/dx025/dt4.h5 a.h5+b.h5  # b: realizations 40 to 79
"""

import argparse
import sys
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tsblister.theory import ensemble_exponent  # noqa: E402

TIMES = (1e-4, 1e-3, 1e-2)
WINDOWS = ((1e-4, 1e-3), (1e-3, 1e-2))
QUANTITIES = ("R", "front", "H", "R_excess")  # R_excess: the contour-free radius
REACH = 1.2  # a time counts as reached when the last save is within this factor of it


def reached(t, time):
    """Whether saves t reach time (a shorter run's later times and windows stay blank)."""
    return time <= t[-1] * REACH


def same_saves(a, b, dt):
    """Whether two runs saved at the same times (arrays, or one save each), to the rounding
    of a save to a step <= dt."""
    return a.shape == b.shape and np.abs(a - b).max() <= 2 * dt


def read_one(path):
    with h5py.File(path, "r") as f:
        p, e, t = f["parameters"].attrs, f["ensemble"], f["diagnostics/t"][:]
        spacing = float(np.diff(f["grid/x"][:2])[0])
        steps = round(t[-1] / float(p["dt"]))
        return {"dx": spacing, "dt": float(p["dt"]), "t": t, "M": len(e["R"]),
                "realization": e["realization"][:],
                "rejected": e["rejections"][:, -1].sum() / (steps * len(e["R"])),
                **{q: e[q][:] for q in QUANTITIES if q in e}}


def read(spec):
    """One ensemble: an output, or outputs joined by "+" (the same grid, dt and saves;
    other realizations)."""
    paths = spec.split("+")
    parts = [read_one(path) for path in paths]
    first = parts[0]
    for path, part in zip(paths[1:], parts[1:]):
        if (part["dx"], part["dt"]) != (first["dx"], first["dt"]) \
                or not same_saves(part["t"], first["t"], first["dt"]):
            sys.exit(f"dx_study: {path} ran another grid, dt or saves than {paths[0]}")
    ids = np.concatenate([part["realization"] for part in parts])
    if len(np.unique(ids)) < len(ids):
        sys.exit(f"dx_study: the outputs of {spec} repeat a realization")
    M = len(ids)
    return {**first, "M": M, "realization": ids,
            "rejected": sum(part["rejected"] * part["M"] for part in parts) / M,
            **{q: np.concatenate([part[q] for part in parts]) for q in QUANTITIES
               if all(q in part for part in parts)}}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+",
                    help="ensemble outputs (or outputs joined by '+'), the reference first")
    runs = [read(p) for p in ap.parse_args().files]
    for q in QUANTITIES:
        if any(q not in run for run in runs):
            print(f"\n{q}: not in every file (written before it was recorded)")
            continue
        cols = [f"<{q}>({t:g})" for t in TIMES] + [f"exponent [{lo:g}, {hi:g}] (95%)"
                                                   for lo, hi in WINDOWS]
        print(f"\n| dx | dt | M | rejected | {' | '.join(cols)} |")
        print("|" + "---|" * (4 + len(cols)))
        ref = None
        for run in runs:
            M, t = run["M"], run["t"]
            marks = [int(np.argmin(np.abs(np.log(np.maximum(t, 1e-30) / m)))) for m in TIMES]
            mean = [run[q][:, i].mean() for i in marks]
            se = [run[q][:, i].std(ddof=1) / np.sqrt(M) for i in marks]
            cells = []
            for k in range(len(TIMES)):
                if not reached(t, TIMES[k]):
                    cells.append("")
                    continue
                cell = f"{mean[k]:.4f} ± {se[k]:.4f}"
                if ref is not None and reached(ref["run"]["t"], TIMES[k]):
                    t_ref = ref["run"]["t"][ref["marks"][k]]
                    if not same_saves(t[marks[k]], t_ref, max(run["dt"], ref["run"]["dt"])):
                        cell += f" (at {t[marks[k]]:.3g}, the first file at {t_ref:.3g})"
                    else:
                        r = ref["mean"][k]
                        d, s = mean[k] - r, np.hypot(se[k], ref["se"][k])
                        cell += f" ({100 * d / r:+.1f} ± {100 * s / r:.1f}%)"
                cells.append(cell)
            for lo, hi in WINDOWS:
                if not reached(t, hi):
                    cells.append("")
                    continue
                b, s = ensemble_exponent(t, run[q], lo, hi)
                cells.append(f"{b:.3f} ± {1.96 * s:.3f}")
            ref = ref or {"run": run, "mean": mean, "se": se, "marks": marks}
            print(f"| {run['dx']:g} | {run['dt']:.4g} | {M} | {run['rejected']:.4f} | "
                  + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
