"""Spreading against dx: ensemble outputs at different grids (each at its own dt), read and
compared. The ensembles are independent (a grid's faces draw their own Brownian path), so
a difference's standard error combines both.

Prints, for each file: dx, dt, realizations, the rejected fraction, <R>, <front>, <H> and
<R_excess> at the saves nearest 1e-4, 1e-3 and 1e-2 (mean ± SE over the realizations),
their exponents over [1e-4, 1e-3] and [1e-3, 1e-2] (95% jackknife intervals), and each
value's change against the first file (± the combined SE); a time or window that a
shorter run does not reach is left blank, and so is a change at a time the first file
does not reach.

    python bench/dx_study.py out/campaign/fig35_N8.h5 out/dx_study/dx025/dt3.h5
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


def read(path):
    with h5py.File(path, "r") as f:
        p, e, t = f["parameters"].attrs, f["ensemble"], f["diagnostics/t"][:]
        spacing = float(np.diff(f["grid/x"][:2])[0])
        steps = round(t[-1] / float(p["dt"]))
        rejected = e["rejections"][:, -1].sum() / (steps * len(e["R"]))
        return {"dx": spacing, "dt": float(p["dt"]), "t": t, "M": len(e["R"]),
                "rejected": rejected, **{q: e[q][:] for q in QUANTITIES if q in e}}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", help="ensemble outputs, the reference first")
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
                if ref is not None and reached(ref[2], TIMES[k]):
                    d, s = mean[k] - ref[0][k], np.hypot(se[k], ref[1][k])
                    cell += f" ({100 * d / ref[0][k]:+.1f} ± {100 * s / ref[0][k]:.1f}%)"
                cells.append(cell)
            for lo, hi in WINDOWS:
                if not reached(t, hi):
                    cells.append("")
                    continue
                b, s = ensemble_exponent(t, run[q], lo, hi)
                cells.append(f"{b:.3f} ± {1.96 * s:.3f}")
            ref = ref or (mean, se, t)
            print(f"| {run['dx']:g} | {run['dt']:.4g} | {M} | {run['rejected']:.4f} | "
                  + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
