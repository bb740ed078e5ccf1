"""The exponent table (fits of <R> and <H> against the deterministic and stochastic laws)
and the 1D crossover time, as markdown."""

import math
from fractions import Fraction

import numpy as np

from ..theory import EXPONENTS, ensemble_exponent, fit_power_law
from .read import FRONT


def positive(t, *ys):
    """The rows with t > 0 (log axes and fits)."""
    keep = t > 0
    return (t[keep],) + tuple(y[keep] for y in ys)


def frac(value):
    """A rational exponent as text: 2/17."""
    f = Fraction(value).limit_denominator(30)
    return f"{f.numerator}/{f.denominator}" if f.denominator != 1 else f"{f.numerator}"



def fit_window(run, fit_1d, fit_2d):
    """The fit window of a run, clipped to the file's times: (t_min, t_max)."""
    lo, hi = fit_1d if run.dim == 1 else fit_2d
    t = run.t[run.t > 0]
    hi = t.max() if hi is None else hi
    return max(lo, t.min()), min(hi, t.max())


def exponent_rows(camp, fit_1d, fit_2d):
    """One dict per file: fitted exponents of R and H with standard errors (least squares for
    a single run, the jackknife over the realizations for an ensemble), and theory."""
    rows = []
    for run in camp.runs():
        lo, hi = fit_window(run, fit_1d, fit_2d)
        row = {"run": run, "window": (lo, hi)}
        for k, name in enumerate(("R", "H")):
            theory = {reg: EXPONENTS[(run.dim, reg)][k] for reg in ("deterministic",
                                                                    "stochastic")}
            try:
                if run.M > 1:
                    b, se = ensemble_exponent(run.t, getattr(run, f"{name}_all"), lo, hi)
                else:
                    b, se = fit_power_law(run.t, getattr(run, name), lo, hi)
            except ValueError as err:
                row[name] = (None, None, theory, str(err))
                continue
            row[name] = (b, se, theory, None)
        rows.append(row)
    return rows


def crossover_rows(camp, factor=1.1):
    """For each 1D N > 0: (N, t, <R>, R_0) where <R> first exceeds R(N = 0) by `factor`."""
    det = camp.fig35.get(0.0)
    out = []
    for run in camp.fig35.values():
        if not run.noisy:
            continue
        if det is None:
            out.append((run, None, "no N = 0 run"))
            continue
        t0, R0 = positive(det.t, det.R)
        t, R = positive(run.t, run.R)
        keep = (t >= t0[0]) & (t <= t0[-1])
        t, R = t[keep], R[keep]
        ref = np.exp(np.interp(np.log(t), np.log(t0), np.log(R0)))
        ratio = R / ref
        above = np.nonzero(ratio > factor)[0]
        if not above.size:
            out.append((run, None, f"none in the run (t <= {t[-1]:.3g})" if t.size else
                        "no common times"))
            continue
        i = above[0]
        if i == 0:
            tc, Rc, Rc0 = t[0], R[0], ref[0]
            note = "already at the first save"
        else:
            lr = np.log(ratio[i - 1:i + 1])
            s = (math.log(factor) - lr[0]) / (lr[1] - lr[0])
            lt = np.log(t[i - 1:i + 1])
            tc = math.exp(lt[0] + s * (lt[1] - lt[0]))
            Rc = math.exp(np.interp(math.log(tc), lt, np.log(R[i - 1:i + 1])))
            Rc0 = Rc / factor
            note = ""
        out.append((run, (tc, Rc, Rc0), note))
    return out


def _exp_cells(entry):
    b, se, theory, err = entry
    th = " / ".join(f"{frac(theory[r])} ({theory[r]:+.4f})" for r in ("deterministic",
                                                                         "stochastic"))
    if b is None:
        return [f"n/a ({err})", "", th, ""]
    lo, hi = b - 1.96 * se, b + 1.96 * se
    agree = [short for r, short in (("deterministic", "det"), ("stochastic", "stoch"))
             if lo <= theory[r] <= hi]
    return [f"{b:.6f} ± {se:.6f}", f"[{lo:.4f}, {hi:.4f}]", th,
            ", ".join(agree) if agree else "neither"]


def format_table(rows, cross, factor=1.1):
    """The markdown tables: exponents per file, then the 1D crossover."""
    lines = [
        "## Fitted exponents, y ~ t^b (least squares in log-log; ± 1 SE: the fit's for a single "
        "run, the jackknife over the realizations for an ensemble; 95% = ± 1.96 SE)",
        "",
        "| file | dim | N | M | status | fit window | b_R ± SE | b_R 95% | R theory det / "
        "stoch | R theory in 95% | b_H ± SE | b_H 95% | H theory det / stoch | H theory in 95% |",
        "|" + "---|" * 14,
    ]
    for row in rows:
        r = row["run"]
        lo, hi = row["window"]
        cells = [r.name, str(r.dim), f"{r.N:g}", str(r.M), r.status,
                 f"[{lo:.3g}, {hi:.3g}]"] + _exp_cells(row["R"]) + _exp_cells(row["H"])
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "R is the second-moment radius of (h - eps)_+ (front: sqrt(7) R in 1D, 2 R "
              "in 2D); for ensembles the fits are of the ensemble means <R>, <H>.", ""]
    lines += [f"## Crossover (1D): first time <R>(t) exceeds R(t) of N = 0 by "
              f"{100 * (factor - 1):.0f}%", ""]
    if not cross:
        lines.append("(no 1D runs with N > 0)")
    else:
        lines += ["| file | N | M | t_x | <R>(t_x) | R_N=0(t_x) | front sqrt(7)<R> | note |",
                  "|" + "---|" * 8]
        for run, hit, note in cross:
            if hit is None:
                cells = [run.name, f"{run.N:g}", str(run.M), note, "", "", "", ""]
            else:
                tc, Rc, Rc0 = hit
                cells = [run.name, f"{run.N:g}", str(run.M), f"{tc:.3e}", f"{Rc:.4f}",
                         f"{Rc0:.4f}", f"{FRONT[1] * Rc:.4f}", note]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"

