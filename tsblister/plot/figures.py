"""Figures 2 to 5 of the paper from a loaded Campaign (matplotlib, Agg)."""

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm, TwoSlopeNorm  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from ..theory import EXPONENTS  # noqa: E402
from .read import FRONT, notice  # noqa: E402
from .tables import frac, positive  # noqa: E402

T_FIG2 = 1.4e-4  # the paper's 2D figure time
T_FIG3 = 7.8e-3  # the paper's 1D figure time
FILM_MULTIPLE = 3  # the contour h = 3 eps ("three times the film")
FRONT_TEX = {1: r"\sqrt{7}", 2: "2"}
STYLE = {
    "font.size": 11, "axes.labelsize": 13, "axes.titlesize": 12, "legend.fontsize": 9,
    "xtick.labelsize": 10, "ytick.labelsize": 10, "savefig.dpi": 150, "lines.linewidth": 1.6,
}



def _pair(runs):
    """(the N = 0 run or None, the noisy run with the largest N or None)."""
    noisy = [r for r in runs.values() if r.noisy]
    return runs.get(0.0), (noisy[-1] if noisy else None)


def _colors(runs):
    """A colour per run: black for N = 0, plasma for increasing N > 0."""
    noisy = [r.N for r in runs if r.noisy]
    cmap = plt.get_cmap("plasma")
    out = {}
    for r in runs:
        k = noisy.index(r.N) if r.noisy else 0
        out[r.N] = cmap(0.1 + 0.75 * k / max(len(noisy) - 1, 1)) if r.noisy else "k"
    return out


def _absent(ax, what):
    """A blank panel that says which input is missing."""
    ax.text(0.5, 0.5, what, ha="center", va="center", transform=ax.transAxes,
            fontsize=12, color="0.4")
    ax.set_axis_off()


def _letters(axes):
    """Prefix the titles of the visible panels with a), b), ..."""
    for ax, letter in zip(axes, "abcdefgh"):
        if ax.axison:
            ax.set_title(f"{letter}) {ax.get_title()}")


def _guide(ax, t, t_ref, y_ref, exponent, text, **kw):
    """A power-law guide y_ref (t/t_ref)^exponent over the times t, labelled in the legend."""
    t = np.geomspace(t[0], t[-1], 20)
    ax.plot(t, y_ref * (t / t_ref) ** exponent, ls="--", lw=1.3, label=text, **kw)


def _log_edges(t):
    """Cell edges between log-spaced centres (for pcolormesh on a log axis)."""
    lt = np.log(t)
    if lt.size == 1:
        return np.exp(lt + np.array([-0.5, 0.5]))
    mid = 0.5 * (lt[1:] + lt[:-1])
    return np.exp(np.concatenate([[2 * lt[0] - mid[0]], mid, [2 * lt[-1] - mid[-1]]]))


def _lin_edges(x):
    mid = 0.5 * (x[1:] + x[:-1])
    return np.concatenate([[2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]])


def _moments_1d(x, h, eps):
    """(X, R): centre and second-moment radius of (h - eps)_+ on the nodes."""
    w = np.clip(h - eps, 0, None)
    m = np.trapezoid(w, x)
    if m <= 0:
        return 0.0, 0.0
    X = np.trapezoid(x * w, x) / m
    return X, math.sqrt(np.trapezoid((x - X) ** 2 * w, x) / m)


def _front_1d(x, h, level):
    """Largest x > 0 where h > level (the right front on a cut), or NaN."""
    above = np.nonzero((h > level) & (x > 0))[0]
    return float(x[above[-1]]) if above.size else float("nan")


def _in_window(times, window, what):
    """Snapshot indices with t in window; else the last decade of the snapshots (notice)."""
    t = np.asarray(times)
    idx = np.nonzero((t >= window[0]) & (t <= window[1]))[0]
    if idx.size >= 2:
        return idx
    last = t.max()
    idx = np.nonzero((t >= last / 10) & (t > 0))[0]
    notice(f"{what}: fewer than 2 snapshots in [{window[0]:g}, {window[1]:g}]; "
           f"using [{last / 10:.3g}, {last:.3g}]")
    return idx



def fig2(camp, args):
    """2D: h (N = 0) and <h> (N > 0) near t = 1.4e-4, their difference, a cut through the
    front, and H(t)."""
    det, sto = _pair(camp.fig2)
    if det is None and sto is None:
        notice("fig2 skipped: no fig2_N*.h5 files")
        return None
    fig, axes = plt.subplots(2, 3, figsize=(15, 9), layout="constrained")
    (a_det, a_sto, a_dif), (a_cut, a_zoom, a_H) = axes
    fields = {}
    for ax, run, tag in ((a_det, det, "fig2_N0.h5"), (a_sto, sto, "fig2_N1.h5")):
        if run is None:
            _absent(ax, f"{tag} absent")
            notice(f"fig2: no {tag}; its panels are left blank")
            continue
        t, h = run.nearest_snapshot(T_FIG2, mean=True)
        fields[run.N] = (run, t, h)
    vmax = max((h.max() for _, _, h in fields.values()), default=1.0)
    for ax, run in ((a_det, det), (a_sto, sto)):
        if run is None:
            continue
        _, t, h = fields[run.N]
        im = ax.pcolormesh(run.x, run.y, h, shading="nearest", cmap="viridis", vmin=0,
                           vmax=vmax, rasterized=True)
        level = FILM_MULTIPLE * run.eps
        ax.contour(run.x, run.y, h, [level], colors="w", linewidths=1.4)
        R, X = run.at(t, run.R), run.at(t, run.X)
        ax.add_patch(Circle(tuple(np.atleast_1d(X)[:2]), FRONT[2] * R, fill=False, ec="w",
                            ls=":", lw=1.2))
        sym = r"\langle h\rangle" if run.M > 1 else "h"
        ax.set_title(f"${sym}(x, y)$, {run.label()}, $t = {_tex(t)}$")
        ax.set(xlabel="$x$", ylabel="$y$", aspect="equal")
        fig.colorbar(im, ax=ax, label=f"${sym}$", shrink=0.85)
        ax.legend(handles=[Line2D([], [], c="w", lw=1.4, label=f"$h = {level:g}$ "
                                  rf"$(3\epsilon)$"),
                           Line2D([], [], c="w", ls=":", label=r"$2R$ (self-similar front)")],
                  loc="upper right", facecolor="0.3", labelcolor="w", framealpha=0.8)
    # difference and cuts
    if det is not None and sto is not None and fields[det.N][2].shape == fields[sto.N][2].shape:
        _fig2_difference(a_dif, fig, det, sto, fields)
        _fig2_cuts(a_cut, a_zoom, a_dif, det, sto, fields)
    else:
        why = ("needs fig2_N0.h5 and fig2_N1.h5" if det is None or sto is None else
               "the two runs' grids differ")
        for ax in (a_dif, a_cut, a_zoom):
            _absent(ax, f"$\\Delta h$ and cuts:\n{why}")
        if det is not None and sto is not None:
            notice("fig2: the two runs have different grids; no difference or cut panels")
    _fig2_height(a_H, det, sto)
    _letters(axes.flat)
    return fig


def _tex(value):
    """A number as TeX, e.g. 1.4\\times10^{-4}."""
    m, e = f"{value:.2e}".split("e")
    m = m.rstrip("0").rstrip(".")
    return f"{m}\\times 10^{{{int(e)}}}"


def _fig2_difference(ax, fig, det, sto, fields):
    _, t0, h0 = fields[det.N]
    _, t1, h1 = fields[sto.N]
    dh = h0 - h1
    a = float(np.max(np.abs(dh))) or 1.0
    im = ax.pcolormesh(det.x, det.y, dh, shading="nearest", cmap="RdBu_r",
                       norm=TwoSlopeNorm(0.0, -a, a), rasterized=True)
    ax.contour(det.x, det.y, h0, [FILM_MULTIPLE * det.eps], colors="k", linewidths=1.0)
    ax.contour(sto.x, sto.y, h1, [FILM_MULTIPLE * sto.eps], colors="k", linewidths=1.0,
               linestyles="--")
    ax.set(xlabel="$x$", ylabel="$y$", aspect="equal")
    when = (f"$t = {_tex(t0)}$" if math.isclose(t0, t1, rel_tol=1e-6) else
            f"$t = {_tex(t0)}$ and ${_tex(t1)}$")
    ax.set_title(r"$\Delta h = h_{N=0} - \langle h\rangle_{N=%g}$" % sto.N + "\n" + when)
    fig.colorbar(im, ax=ax, label=r"$\Delta h$", shrink=0.85)
    ax.legend(handles=[Line2D([], [], c="k", label="$h = 3\\epsilon$, $N = 0$"),
                       Line2D([], [], c="k", ls="--", label="$h = 3\\epsilon$, "
                              f"$N = {sto.N:g}$")], loc="upper right")


def _fig2_cuts(a_cut, a_zoom, a_dif, det, sto, fields):
    """Cut along y = 0 over the domain, and a zoom on the front with a log h axis."""
    j = int(np.argmin(np.abs(det.y)))
    y0 = det.y[j]
    _, t0, h0 = fields[det.N]
    _, t1, h1 = fields[sto.N]
    level = FILM_MULTIPLE * det.eps
    fronts = [_front_1d(det.x, h[j], level) for h in (h0, h1)]
    xf = np.nanmax(fronts) if np.isfinite(fronts).any() else 0.5 * det.x[-1]
    xlo, xhi = max(0.0, 0.6 * xf), min(det.x[-1], 1.5 * xf)
    realization = sto.nearest_snapshot(T_FIG2, mean=False)[1][j] if sto.M > 1 else None
    for ax in (a_cut, a_zoom):
        ax.plot(det.x, h0[j], "k-", label="$h$, $N = 0$")
        ax.plot(sto.x, h1[j], "-", c="C3", label=rf"$\langle h\rangle$, $N = {sto.N:g}$")
        if realization is not None:
            ax.plot(sto.x, realization, "-", c="C3", lw=0.8, alpha=0.35,
                    label=f"one realization, $N = {sto.N:g}$")
        ax.axhline(det.eps, c="0.5", ls=":", lw=1, label=rf"film $\epsilon = {det.eps:g}$")
        ax.axhline(level, c="0.5", ls="--", lw=1, label=r"$3\epsilon$")
        ax.set_xlabel("$x$")
    a_cut.set_ylabel(f"$h(x, y = {y0:.2g})$")
    a_cut.set_ylim(0, 1.08 * max(h0[j].max(), h1[j].max(),
                                 realization.max() if realization is not None else 0))
    span = a_cut.axvspan(xlo, xhi, color="0.85", zorder=0)
    a_cut.set_title(f"cut along $y = {y0:.2g}$")
    a_cut.legend(handles=[span], labels=["zoomed in (e); dashed box in (c)"], loc="upper left")
    a_zoom.set_xlim(xlo, xhi)
    inside = (det.x >= xlo) & (det.x <= xhi)
    hmin = min(h0[j][inside].min(), h1[j][inside].min(), det.eps)
    a_zoom.set_yscale("log")
    a_zoom.set_ylim(0.5 * hmin, 1.5 * max(h0[j][inside].max(), h1[j][inside].max()))
    a_zoom.set_ylabel(f"$h(x, y = {y0:.2g})$")
    a_zoom.set_title("front (log h): the film ahead of the blister")
    a_zoom.legend(loc="upper right")
    a_dif.add_patch(Rectangle((xlo, y0 - 0.04), xhi - xlo, 0.08, fill=False, ec="k",
                              ls="--", lw=1.2))


def _fig2_height(ax, det, sto):
    """H(t) on log axes with the t^(-2/11) guide."""
    runs = [r for r in (det, sto) if r is not None]
    for r in runs:
        t, H, sem = positive(r.t, r.H, r.H_sem)
        c = "k" if not r.noisy else "C3"
        ax.loglog(t, H, "-", c=c, label=("$H$" if not r.noisy else r"$\langle H\rangle$")
                  + f", {r.label()}")
        if r.M > 1:
            ax.fill_between(t, H - sem, H + sem, color=c, alpha=0.25, lw=0)
    ref = det or sto
    t, H = positive(ref.t, ref.H)
    late = t >= min(1e-5, t[-1] / 10)
    b = EXPONENTS[(2, "deterministic")][1]
    tt = t[late]
    _guide(ax, tt, tt[-1], 0.75 * H[late][-1], b, rf"$\propto t^{{{frac(b)}}}$", c="C0")
    ax.axvline(T_FIG2, c="0.6", ls=":", lw=1, label=f"$t = {_tex(T_FIG2)}$ (a-e)")
    ax.set(xlabel="$t$", ylabel=r"$H = \max\, h$")
    ax.set_title("height of the blister")
    ax.legend(loc="lower left")


def fig3(camp, args):
    """1D: profiles h(x) near t = 7.8e-3 for every N (ensemble mean; one realization faint)."""
    if not camp.fig35:
        notice("fig3 skipped: no fig35_N*.h5 files")
        return None
    runs = list(camp.fig35.values())
    colors = _colors(runs)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6), layout="constrained")
    far = []
    for r in runs:
        t, hm = r.nearest_snapshot(T_FIG3, mean=True)
        if abs(math.log(t / T_FIG3)) > 0.1:
            far.append(f"{r.name} t = {t:.3g}")
        sym = r"\langle h\rangle" if r.M > 1 else "h"
        for ax in axes:
            ax.plot(r.x, hm, c=colors[r.N], label=f"${sym}$, {r.label()}, $t = {_tex(t)}$")
            if r.M > 1:
                ax.plot(r.x, r.nearest_snapshot(T_FIG3, mean=False)[1], c=colors[r.N],
                        lw=0.8, alpha=0.35)
    if far:
        notice("fig3: nearest snapshot far from t = 7.8e-3: " + ", ".join(far))
    eps = runs[0].eps
    for ax in axes:
        ax.axhline(FILM_MULTIPLE * eps, c="0.5", ls="--", lw=1)
        ax.set(xlabel="$x$", ylabel="$h$", xlim=(min(r.x[0] for r in runs),  # the widest box
                                                 max(r.x[-1] for r in runs)))
    axes[0].set_title(f"profiles near $t = {_tex(T_FIG3)}$")
    axes[1].set_yscale("log")
    top = max(float(np.max(r.nearest_snapshot(T_FIG3, mean=False)[1])) for r in runs)
    axes[1].set_ylim(eps / 10, 1.5 * top)  # the limiter can leave h ~ 1e-100 in a realization
    axes[1].set_title(r"log $h$: film and front (faint: one realization; dashed: $3\epsilon$)")
    axes[0].legend(loc="upper right")
    return fig


def fig4(camp, args):
    """1D: space-time maps of h for N = 0 and the largest N (one realization), h = 3 eps."""
    det, sto = _pair(camp.fig35)
    if det is None and sto is None:
        notice("fig4 skipped: no fig35_N*.h5 files")
        return None
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2), layout="constrained", sharey=True)
    maps = [(ax, r) for ax, r in zip(axes, (det, sto))]
    for r in (det, sto):
        if r is not None:
            r.require_snapshots()
    hmax = max(float(r.snap_h.max()) for _, r in maps if r is not None and r.snap_h.size)
    eps = (det or sto).eps
    norm = LogNorm(vmin=eps / 3, vmax=hmax)
    im = None
    for ax, r in maps:
        if r is None:
            _absent(ax, "fig35_N0.h5 absent" if ax is axes[0] else "no fig35 file with N > 0")
            notice("fig4: " + ("no fig35_N0.h5" if ax is axes[0] else "no 1D run with N > 0")
                   + "; its panel is left blank")
            continue
        keep = r.snap_t > 0
        t, h = r.snap_t[keep], r.snap_h[keep]
        im = ax.pcolormesh(_lin_edges(r.x), _log_edges(t), np.clip(h, norm.vmin, None),
                           norm=norm, cmap="viridis", rasterized=True)
        ax.contour(r.x, t, h, [FILM_MULTIPLE * r.eps], colors="w", linewidths=1.3)
        XR = np.array([_moments_1d(r.x, hi, r.eps) for hi in h])
        for sign in (-1, 1):
            ax.plot(XR[:, 0] + sign * FRONT[1] * XR[:, 1], t, c="C1", ls="--", lw=1.2)
        ax.set_yscale("log")
        ax.set_xlim(r.x[0], r.x[-1])  # the front line may leave the domain
        ax.set_xlabel("$x$")
        what = "one realization" if r.M > 1 else "single run"
        ax.set_title(f"$h(x, t)$, {r.label()}, {what}")
        ax.legend(handles=[Line2D([], [], c="w", lw=1.3, label=rf"$h = 3\epsilon = "
                                  rf"{FILM_MULTIPLE * r.eps:g}$"),
                           Line2D([], [], c="C1", ls="--", label=r"$X \pm \sqrt{7}R$ "
                                  "(self-similar front)")],
                  loc="upper left", facecolor="0.3", labelcolor="w", framealpha=0.8)
    axes[0].set_ylabel("$t$")
    if det is not None and sto is not None:  # compare over the times both runs cover
        first = max(r.snap_t[r.snap_t > 0][0] for r in (det, sto))
        last = min(r.snap_t[-1] for r in (det, sto))
        if last > first:
            axes[0].set_ylim(first, last)
    if im is not None:
        fig.colorbar(im, ax=axes, label="$h$ (log scale)", shrink=0.9, extend="min")
    return fig


def fig5(camp, args):
    """1D: <R>(t) for every N with guides t^(2/17), t^(1/4); collapsed profiles for N = 0
    (x/R, h/H) and for the largest N (x t^(-1/4), h t^(1/4))."""
    if not camp.fig35:
        notice("fig5 skipped: no fig35_N*.h5 files")
        return None
    runs = list(camp.fig35.values())
    colors = _colors(runs)
    det, sto = _pair(camp.fig35)
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8), layout="constrained")
    _fig5_radius(axes[0], runs, colors, det, sto)
    if det is not None:
        _collapse(axes[1], det, args.collapse, stochastic=False)
    else:
        _absent(axes[1], "fig35_N0.h5 absent")
        notice("fig5: no fig35_N0.h5; panel b left blank")
    if sto is not None:
        _collapse(axes[2], sto, args.collapse, stochastic=True)
    else:
        _absent(axes[2], "no fig35 file with N > 0")
        notice("fig5: no 1D run with N > 0; panel c left blank")
    _letters(axes)
    return fig


def _fig5_radius(ax, runs, colors, det, sto):
    """<front>(t) of the blister region with its 95% band (1.96 SE over the realizations),
    or <R> for files written before the front was a diagnostic."""
    fronts = all(np.isfinite(r.front).any() for r in runs)
    for r in runs:
        y, sem = (r.front, r.front_sem) if fronts else (r.R, r.R_sem)
        t, y, sem = positive(r.t, y, sem)
        name = r"\mathrm{front}" if fronts else "R"
        if r.M > 1:
            ax.loglog(t, y, c=colors[r.N], marker="o", ms=3, lw=1.2,
                      label=rf"$\langle {name}\rangle$, " + r.label())
            ax.fill_between(t, y - 1.96 * sem, y + 1.96 * sem, color=colors[r.N], alpha=0.25,
                            lw=0)
        else:
            ax.loglog(t, y, c=colors[r.N], label=f"${name}$, " + r.label())
    ax.set(xscale="log", yscale="log", xlabel="$t$",
           ylabel=r"$\langle$front$\rangle$ of the $h = 3\epsilon$ region (band: 95%)"
           if fronts else r"$\langle R\rangle$  (second moment; front $\approx\sqrt{7}R$)")
    b_det, b_sto = EXPONENTS[(1, "deterministic")][0], EXPONENTS[(1, "stochastic")][0]
    for run, b, factor, c in ((det, b_det, 0.8, "C0"), (sto, b_sto, 1.25, "C2")):
        if run is None:
            continue
        t, R = positive(run.t, run.front if fronts else run.R)
        late = t >= min(1e-4, t[-1] / 10)  # from the start of the default fit window
        _guide(ax, t[late], t[late][0], factor * R[late][0], b,
               rf"$\propto t^{{{frac(b)}}}$", c=c)
    ax.set_title("spreading radius")
    ax.legend(loc="upper left")


def _collapse(ax, run, window, stochastic):
    """Profiles at the snapshot times in `window`, rescaled, with their mean (dashed)."""
    if not np.any(run.snap_t > 0):
        _absent(ax, f"{run.name}: no snapshots")
        notice(f"fig5: {run.name} has no snapshots; its collapse panel is left blank")
        return
    idx = _in_window(run.snap_t, window, f"fig5 {run.name}")
    ts = run.snap_t[idx]
    cmap = plt.get_cmap("viridis")
    curves = []
    for k, (i, t) in enumerate(zip(idx, ts)):
        h = run.h_mean[i]
        X = float(np.atleast_1d(run.at(t, run.X))[0])
        if stochastic:
            b = EXPONENTS[(1, "stochastic")][0]
            xi, eta = (run.x - X) * t ** (-b), h * t ** b
        else:
            xi, eta = (run.x - X) / run.at(t, run.R), h / run.at(t, run.H)
        curves.append((xi, eta))
        ax.plot(xi, eta, c=cmap(k / max(len(ts) - 1, 1)), lw=1.0)
    lo = max(c[0][0] for c in curves)
    hi = min(c[0][-1] for c in curves)
    grid = np.linspace(lo, hi, 400)
    mean = np.mean([np.interp(grid, xi, eta) for xi, eta in curves], axis=0)
    ax.plot(grid, mean, "k--", lw=2, label="mean profile")
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=LogNorm(ts.min(), ts.max()))
    plt.colorbar(sm, ax=ax, label="$t$")
    sym = r"\langle h\rangle" if run.M > 1 else "h"
    if stochastic:
        ax.set(xlabel=r"$(x - X)\, t^{-1/4}$", ylabel=f"${sym}\\, t^{{1/4}}$")
        ax.set_title(f"{run.label()}, stochastic scaling")
    else:
        for sign in (-1, 1):
            ax.axvline(sign * FRONT[1], c="0.5", ls=":", lw=1)
        ax.plot([], [], c="0.5", ls=":", label=r"front $\pm\sqrt{7}$")
        ax.set(xlabel=r"$(x - X)/R(t)$", ylabel=f"${sym}/H(t)$")
        ax.set_title(f"{run.label()}, self-similar scaling")
    ax.legend(loc="upper right")


FIGURES = {"fig2": fig2, "fig3": fig3, "fig4": fig4, "fig5": fig5}


def save(fig, out, name):
    """FIG_DIR/name.png and .pdf; returns the paths."""
    paths = [out / f"{name}.png", out / f"{name}.pdf"]
    for p in paths:
        fig.savefig(p)
    plt.close(fig)
    return paths

