"""The 2D stochastic law without a contour: ensembles at several dt and boxes, read and
compared (docs/reproduction.md, "The 2D stochastic law at N = 16, without a contour").

Each argument is one ensemble: an output file, or files joined by "+" (their realizations
together, over the save times they share). Prints, for each: dt, the box, realizations, the
rejected moves (those for h <= 0), <R_excess>, <H>, <R> and <front> at the saves nearest
1e-6, 1e-5, 1e-4 and 1e-3 (mean ± SE over the realizations), and the exponents of
<R_excess> and <H> over [1e-6, 1e-5] and [1e-5, 1e-4] (95% jackknife intervals). Then each
ensemble against the one before it: realization by realization (in %, ± SE) where both have
the same box and realizations (the same Brownian paths, the dt halved), otherwise as
independent ensembles (the difference over its combined SE).

    python bench/law2d_study.py out/law2d/n16/dt2e-7.h5 out/law2d/n16/dt1e-7.h5 \
        out/law2d/n16/dt2.5e-8.h5+out/law2d/n16/dt2.5e-8_more.h5
"""

import argparse
import sys
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from box_study import mean_se, row  # noqa: E402
from tsblister.theory import ensemble_exponent  # noqa: E402

TIMES = (1e-6, 1e-5, 1e-4, 1e-3)
WINDOWS = ((1e-6, 1e-5), (1e-5, 1e-4))
QUANTITIES = ("R_excess", "H", "R", "front")


def read(spec):
    """{t, L, dt, realization, rejected, nonpositive, quantity: [M, nt]} of an ensemble."""
    parts = []
    for path in spec.split("+"):
        with h5py.File(path, "r") as f:
            p, e = f["parameters"].attrs, f["ensemble"]
            if "R_excess" not in e:
                sys.exit(f"law2d_study: {path} has no R_excess (written before it existed)")
            parts.append({"t": f["diagnostics/t"][:], "L": float(p["L"]), "dt": float(p["dt"]),
                          "realization": e["realization"][:],
                          **{k: e[k][:] for k in QUANTITIES + ("rejections", "nonpositive",
                                                               "moves")}})
    nt = min(len(q["t"]) for q in parts)
    out = {"t": parts[0]["t"][:nt], "L": parts[0]["L"], "dt": parts[0]["dt"],
           "realization": np.concatenate([q["realization"] for q in parts])}
    for k in QUANTITIES + ("rejections", "nonpositive", "moves"):
        out[k] = np.concatenate([q[k][:, :nt] for q in parts])
    moves = out["moves"][:, -1].sum()
    out["rejected"] = out["rejections"][:, -1].sum() / moves
    out["for_h"] = out["nonpositive"][:, -1].sum() / moves
    return out


def nearest(t, x):
    """Index of the save nearest x (log scale), or None beyond the run's end."""
    return None if x > t[-1] * 1.01 else row(t, x)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("ensembles", nargs="+", help="output files, or files joined by '+'")
    a = ap.parse_args(argv)
    runs = [(spec, read(spec)) for spec in a.ensembles]
    for spec, r in runs:
        m = len(r["realization"])
        print(f"\n{spec}: dt {r['dt']:g}, box [-{r['L']:g}, {r['L']:g}]^2, {m} realizations, "
              f"rejected {100 * r['rejected']:.2f}% ({100 * r['for_h']:.2f}% for h <= 0)")
        print("| t | " + " | ".join(f"<{k}>" for k in QUANTITIES) + " |")
        for x in TIMES:
            i = nearest(r["t"], x)
            if i is not None:
                cells = ["%.4f ± %.4f" % mean_se(r[k][:, i]) for k in QUANTITIES]
                print(f"| {r['t'][i]:.3g} | " + " | ".join(cells) + " |")
        for lo, hi in WINDOWS:
            if hi <= r["t"][-1] * 1.01:
                cells = []
                for k in ("R_excess", "H"):
                    b, se = ensemble_exponent(r["t"], r[k], lo * 0.999, hi * 1.001)
                    cells.append(f"b_{k} {b:+.3f} ± {1.96 * se:.3f}")
                print(f"[{lo:g}, {hi:g}]: " + "; ".join(cells) + " (95%)")
    for (sa, ra), (sb, rb) in zip(runs, runs[1:]):
        paired = ra["L"] == rb["L"] and np.array_equal(ra["realization"], rb["realization"])
        print(f"\n{sb} against {sa}: " + ("paired, in % ± SE" if paired else
                                          "independent, in % (z)"))
        for x in TIMES:
            i, j = nearest(ra["t"], x), nearest(rb["t"], x)
            if i is None or j is None:
                continue
            cells = []
            for k in QUANTITIES:
                ya, yb = ra[k][:, i], rb[k][:, j]
                if paired:
                    d = 100 * (yb / ya - 1)
                    cells.append(f"{k} {d.mean():+.1f} ± {d.std(ddof=1) / np.sqrt(len(d)):.1f}")
                else:
                    (ma, ea), (mb, eb) = mean_se(ya), mean_se(yb)
                    cells.append(f"{k} {100 * (mb / ma - 1):+.1f} ({(mb - ma) / np.hypot(ea, eb):+.1f})")
            print(f"{ra['t'][i]:.3g}: " + "; ".join(cells))


if __name__ == "__main__":
    main()
