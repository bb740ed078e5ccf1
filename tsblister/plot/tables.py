"""The exponent table (fits of <R> and <H> against the deterministic and stochastic laws)
and the 1D crossover time, as markdown."""

import math
from fractions import Fraction

import numpy as np

from ..regimes import crossover_time
from ..theory import AREA_1D, EXPONENTS, ensemble_exponent, fit_power_law

# The 1D laws A t^(2/17) and c (N^2 V t)^(1/4) cross at t_x ~ c^(-68/9)
CROSSOVER_POWER = 1 / (EXPONENTS[(1, "stochastic")][0] - EXPONENTS[(1, "deterministic")][0])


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
        for name, k in (("R", 0), ("H", 1), ("front", 0)):  # the front follows R's law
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


def _mean_se(run, name):
    """<name> at the last save, ± its SE over the realizations (a single run: the value)."""
    values = getattr(run, f"{name}_all")[:, -1]
    if len(values) < 2:
        return f"{values[0]:.4f}"
    return f"{values.mean():.4f} ± {values.std(ddof=1) / math.sqrt(len(values)):.4f}"


def format_table(rows, cross, factor=1.1):
    """The markdown tables: exponents per file, the front and the last values, then the 1D
    crossover against theory."""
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
    lines += ["", "R is the second-moment radius of (h - eps)_+ over the blister region, and "
              "the front half its extent (2D: the radius of its area's disc); for ensembles "
              "the fits are of the ensemble means <R>, <H>, <front>.", ""]
    lines += ["## The blister front, and the values at the last save (mean ± SE over the "
              "realizations)", "",
              "| file | dim | N | M | fit window | b_front ± SE | b_front 95% | front theory "
              "in 95% | t | <R> | <front> | <H> |", "|" + "---|" * 12]
    for row in rows:
        r = row["run"]
        lo, hi = row["window"]
        b = _exp_cells(row["front"])
        values = [_mean_se(r, name) for name in ("R", "front", "H")]
        lines.append("| " + " | ".join([r.name, str(r.dim), f"{r.N:g}", str(r.M),
                                        f"[{lo:.3g}, {hi:.3g}]", b[0], b[1], b[3],
                                        f"{r.t[-1]:.3g}"] + values) + " |")
    lines += ["", f"## Crossover (1D): first time <R>(t) exceeds R(t) of N = 0 by "
              f"{100 * (factor - 1):.0f}%", "",
              "Theory: tsblister.regimes.crossover_time, where the peeling law's front equals "
              "R_s = (N^2 V t)^(1/4) (prefactor 1, which the scaling does not fix); c is the "
              "prefactor of R_s that puts the theory's t_x on the measured one "
              f"(t_x ~ c^(-{frac(CROSSOVER_POWER)})).", ""]
    if not cross:
        lines.append("(no 1D runs with N > 0)")
    else:
        lines += ["| file | N | M | t_x | <R>(t_x) | R_N=0(t_x) | <front>(t_x) | t_x theory | "
                  "theory / measured | c | note |", "|" + "---|" * 11]
        for run, hit, note in cross:
            theory = crossover_time(run.N, AREA_1D, 1, eps=run.eps)
            if hit is None:
                cells = [run.name, f"{run.N:g}", str(run.M), note, "", "", "",
                         f"{theory:.3g}", "", "", ""]
            else:
                tc, Rc, Rc0 = hit
                t, front = positive(run.t, run.front)
                fc = math.exp(np.interp(math.log(tc), np.log(t), np.log(front)))
                ratio = theory / tc
                cells = [run.name, f"{run.N:g}", str(run.M), f"{tc:.3e}", f"{Rc:.4f}",
                         f"{Rc0:.4f}", f"{fc:.4f}", f"{theory:.3g}", f"{ratio:.0f}",
                         f"{ratio ** (1 / CROSSOVER_POWER):.2f}", note]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"

