"""Reading a campaign: each output file into a Run (parameters, rows, snapshots), and the
one-line errors of an input the plots cannot use."""

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

PROG = "tsblister.plot"
FRONT = {1: math.sqrt(7.0), 2: 2.0}  # front / second-moment radius, self-similar profile


class PlotInputError(Exception):
    """An input the plots cannot use (one line for the user, naming the file)."""


class EmptyRun(PlotInputError):
    """A readable output file without any saved rows yet (a run just started)."""


def notice(message):
    """One line on stderr."""
    print(f"{PROG}: {message}", file=sys.stderr)



@dataclass
class Run:
    """One output file: its parameters, diagnostics rows and snapshots."""

    path: Path
    N: float
    dim: int
    eps: float
    M: int  # realizations in the file (1: a single run)
    status: str
    t: np.ndarray  # /diagnostics (ensemble means for an ensemble)
    R: np.ndarray
    H: np.ndarray
    X: np.ndarray
    R_sem: np.ndarray  # NaN for a single run
    H_sem: np.ndarray
    R_all: np.ndarray  # [M, times] per realization (one row for a single run)
    H_all: np.ndarray
    front_all: np.ndarray
    front: np.ndarray  # the blister region's front (NaN in files written before it)
    front_sem: np.ndarray
    snap_t: np.ndarray
    snap_h: np.ndarray  # first realization
    h_mean: np.ndarray  # ensemble mean (= snap_h for a single run)
    x: np.ndarray
    y: np.ndarray  # empty in 1D

    @property
    def name(self):
        return self.path.name

    @property
    def noisy(self):
        return self.N > 0

    def label(self):
        return f"$N = {self.N:g}$" + (f" ($M = {self.M}$)" if self.M > 1 else "")

    def require_snapshots(self):
        """Raise EmptyRun if the file holds no snapshot (-blister_snapshot_every 0)."""
        if self.snap_t.size == 0:
            raise EmptyRun(f"{self.name}: no snapshots (-blister_snapshot_every 0?)")

    def nearest_snapshot(self, target, mean=True):
        """(t, h) at the snapshot time nearest `target` in log t; h the mean if `mean`."""
        self.require_snapshots()
        t = np.where(self.snap_t > 0, self.snap_t, np.nan)
        if np.all(np.isnan(t)):
            i = 0
        else:
            i = int(np.nanargmin(np.abs(np.log(t / target))))
        return float(self.snap_t[i]), (self.h_mean if mean else self.snap_h)[i]

    def at(self, t, values):
        """values (one per diagnostics row) at the row nearest time t."""
        return values[int(np.argmin(np.abs(self.t - t)))]


def _open(path):
    try:
        return h5py.File(path, "r", locking=False)  # a running campaign keeps its files open
    except TypeError:  # pragma: no cover - old h5py
        return h5py.File(path, "r")


def _reason(err):
    text = str(err).strip().splitlines()
    return text[0] if text else type(err).__name__


def load_run(path):
    """Read one campaign file into a Run (PlotInputError naming it if it cannot be used)."""
    path = Path(path)
    try:
        with _open(path) as f:
            par = f["parameters"].attrs
            d = f["diagnostics"]
            nt = min(d[k].shape[0] for k in ("t", "R", "H", "X"))  # a file being written
            if nt == 0:                                                # may lag by a row
                raise EmptyRun(f"{path}: no saved rows yet (status {_attr(f, 'status')})")
            t = np.asarray(d["t"][:nt], float)
            rows = {k: np.asarray(d[k][:nt], float) for k in ("R", "H", "X")}
            rows["front"] = np.asarray(d["front"][:nt], float) if "front" in d else \
                np.full(nt, np.nan)
            ens = f.get("ensemble")
            M = int(ens["R"].shape[0]) if ens is not None and "R" in ens else 1
            nan = np.full(nt, np.nan)
            R_sem = np.asarray(ens["R_sem"][:nt], float) if M > 1 else nan
            H_sem = np.asarray(ens["H_sem"][:nt], float) if M > 1 else nan
            front_sem = np.asarray(ens["front_sem"][:nt], float) \
                if M > 1 and "front_sem" in ens else nan
            every = {k: np.asarray(ens[k][:, :nt], float) if M > 1 and k in ens
                     else rows[k][None, :] for k in ("R", "H", "front")}
            s = f["snapshots"]
            ns = min(s["t"].shape[0], s["h"].shape[0])
            snap_t = np.asarray(s["t"][:ns], float)
            snap_h = np.asarray(s["h"][:ns], float)
            h_mean = np.asarray(ens["h_mean"][:ns], float) if M > 1 else snap_h
            g = f["grid"]
            run = Run(
                path=path, N=float(par["N"]), dim=int(par["dim"]), eps=float(par["eps"]),
                M=M, status=_attr(f, "status"), t=t, R=rows["R"], H=rows["H"],
                X=rows["X"], R_sem=R_sem, H_sem=H_sem, R_all=every["R"], H_all=every["H"],
                front_all=every["front"], front=rows["front"], front_sem=front_sem,
                snap_t=snap_t, snap_h=snap_h, h_mean=h_mean, x=np.asarray(g["x"][...], float),
                y=np.asarray(g["y"][...], float) if "y" in g else np.empty(0))
    except PlotInputError:
        raise
    except FileNotFoundError:
        raise PlotInputError(f"{path}: no such file") from None
    except (OSError, KeyError, ValueError, TypeError, IndexError) as err:
        raise PlotInputError(f"{path}: not a readable tsblister output file "
                             f"({_reason(err)})") from None
    if run.snap_h.ndim != run.dim + 1 and run.snap_t.size:
        raise PlotInputError(f"{path}: /snapshots/h has {run.snap_h.ndim - 1} space axes "
                             f"but dim = {run.dim}")
    return run


def _attr(f, key):
    value = f.attrs.get(key, "unknown")
    return value.decode() if isinstance(value, bytes) else str(value)


@dataclass
class Campaign:
    """The runs of a campaign directory: fig2 (2D) and fig35 (1D), each keyed by N."""

    directory: Path
    fig2: dict
    fig35: dict

    def runs(self):
        return list(self.fig2.values()) + list(self.fig35.values())


def load_campaign(directory):
    """Load fig2_N*.h5 and fig35_N*.h5 from `directory` (N from each file's parameters)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise PlotInputError(f"{directory}: " + ("not a directory" if directory.exists()
                                                 else "campaign directory not found"))
    groups = {}
    for prefix, dim in (("fig2", 2), ("fig35", 1)):
        runs = {}
        for path in sorted(directory.glob(f"{prefix}_N*.h5")):
            try:
                run = load_run(path)
            except EmptyRun as err:
                notice(f"{err}; left out")
                continue
            if run.dim != dim:
                raise PlotInputError(f"{path}: dim = {run.dim}, expected {dim} for {prefix}")
            if run.N in runs:
                raise PlotInputError(f"{path}: N = {run.N:g} also in {runs[run.N].name}")
            if run.status != "finished":
                notice(f"{path.name}: status '{run.status}'; plotting what it holds")
            runs[run.N] = run
        groups[prefix] = dict(sorted(runs.items()))
    if not groups["fig2"] and not groups["fig35"]:
        raise PlotInputError(f"{directory}: no campaign files (fig2_N*.h5, fig35_N*.h5)")
    return Campaign(directory, groups["fig2"], groups["fig35"])

