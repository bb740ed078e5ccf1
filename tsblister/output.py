"""The HDF5 output file: self-describing, written by rank 0, flushed at every save.

Layout
  /diagnostics/{t, mass, H, R, X, R_domain, R_excess, front, wall_gap, film_rms,
                 pieces}
                                    one row per save time (X: [nt] in 1D, [nt, 2] in 2D;
                                    diagnostics.py); for an ensemble, the means over the
                                    realizations done
  /interventions/{limited_faces, snes_failures, step_rejections}
                                    cumulative counts at each row (ensemble: summed)
  /snapshots/{t, h}                 h: [ns, nx] or [ns, ny, nx], x fastest (ensemble: the
                                    first realization)
  /ensemble/{R, H, mass, front, ...} [M, nt] per realization, each with _mean and _sem
  /ensemble/{limited_faces, ...}    [M, nt] the interventions of each realization
  /ensemble/h_mean                  [ns, ...] mean height at the snapshot times
  /grid/{x, y}                      node coordinates
  attributes: every PETSc option of the run ("options", in options-file form), each
  -blister_ parameter under /parameters, versions, rank count, "status" (running,
  finished, or why the run stopped), for ensembles "realizations_done", and
  "wall_contact" once the blister region of a realization came within -blister_wall_gap
  of the boundary (the first such row: the box is too small from there on).
"""

import datetime
import os

import h5py
import numpy as np

from .options import InputError
from .diagnostics import NAMES as DIAGNOSTICS, wall_message, watched_gap
from .steppers import INTERVENTIONS

DESCRIPTIONS = {
    "t": "time of the row",
    "mass": "int h dx (trapezoidal rule)",
    "H": "max h",
    "R": "second-moment radius of (h - eps)_+ over the blister region",
    "X": "centre of mass of (h - eps)_+ over the blister region (x[, y])",
    "R_domain": "second-moment radius of (h - eps)_+ over the whole domain (film and box "
                "included)",
    "R_excess": "second-moment radius of the signed excess h - eps over the whole domain "
                "(no contour; the film's fluctuations with their sign)",
    "front": "1D: half the distance between the blister region's outer contour crossings; "
             "2D: radius of the disc of the region's area",
    "wall_gap": "smallest distance from the blister region to the boundary (inf: periodic)",
    "film_rms": "rms of h - eps outside the blister region",
    "pieces": "pieces of h > contour eps in the blister region (1 unless it split)",
    "h": "film height at the nodes, x fastest",
    "limited_faces": "noise face fluxes scaled by the positivity limiter (cumulative)",
    "snes_failures": "failed Newton solves, retried with a smaller step (cumulative)",
    "step_rejections": "rejected steps (cumulative)",
    "rejections": "Metropolis moves rejected, the film staying put (cumulative)",
    "nonpositive": "Metropolis proposals with a node h <= 0 or no Newton solution, rejected "
                   "(cumulative)",
    "moves": "Metropolis moves tried: one a step, or one a block of -blister_block_size "
             "(cumulative; NaN: not recorded before 2026-12-18)",
}


def _dataset(group, name, shape, **kw):
    ds = group.create_dataset(name, shape=(0,) + shape, maxshape=(None,) + shape, dtype="f8", **kw)
    ds.attrs["description"] = DESCRIPTIONS.get(name, name)
    return ds


def _append(ds, row):
    n = ds.shape[0]
    ds.resize(n + 1, axis=0)
    ds[n] = row


def _replace(group, name, data, description):
    if name in group:
        del group[name]
    group[name] = data
    group[name].attrs["description"] = description


def replay(params, resume):
    """What an output held at the checkpoint `resume` (checkpoint.read), for `Output` to
    write again: the finished realizations' ensemble, or (a single run) the rows and
    snapshots it streamed, those of member 0 of rank 0's part."""
    def write(output):
        if params["realizations"] > 1:
            if resume["runs"]:
                output.ensemble(resume["runs"])
        else:
            part = resume["part"]
            rows = {key: [row[0] for row in value] for key, value in part["rows"].items()}
            output.replay_rows(rows, part["snapshots"][0], params["snapshot_every"])
    return write


class Output:
    """The writer (world rank 0) writes; elsewhere (or with no path) every method does nothing."""

    def __init__(self, path, grid, params, metadata, writer, restarts=0, replay=None):
        """A new output file; a restart (restarts > 0) rebuilds it from its checkpoint:
        `replay(self)` writes the rows the checkpoint holds, into PATH.tmp, which then
        replaces PATH. So a restart never reads the output a killed run left (possibly
        half-written), and its output is the uninterrupted run's row for row."""
        self.file, self.restarts = None, restarts
        self.wall_gap, self.first = watched_gap(params), params["realization_first"]
        if not path or not writer:
            return
        target, path = path, (path + ".tmp" if restarts else path)
        self.path = target
        try:
            f = self.file = h5py.File(path, "w")
        except OSError as err:
            raise InputError(f"-blister_output: cannot create '{path}': {err.strerror or err}") \
                from None
        for key, value in metadata.items():
            f.attrs[key] = value
        f.attrs["created"] = datetime.datetime.now(datetime.timezone.utc).isoformat()
        f.attrs["status"] = "running"
        f.attrs["restarts"] = restarts
        par = f.create_group("parameters")
        for key, value in params.items():
            par.attrs[key] = value
        g = f.create_group("grid")
        for name, n, dx in zip("xy", grid.sizes, grid.spacing):
            g[name] = -grid.L + dx * np.arange(n)
        d = f.create_group("diagnostics")
        _dataset(d, "t", ())
        for name in DIAGNOSTICS:
            _dataset(d, name, (2,) if name == "X" and grid.dim == 2 else ())
        i = f.create_group("interventions")
        for name in INTERVENTIONS:
            _dataset(i, name, ())
        s = f.create_group("snapshots")
        field = tuple(reversed(grid.sizes))
        _dataset(s, "t", ())
        _dataset(s, "h", field, chunks=(1,) + field)
        if params["realizations"] > 1:
            f.create_group("ensemble")
            f.attrs["realizations_done"] = 0
        if replay is not None:
            replay(self)
        f.flush()
        if restarts:
            os.fsync(f.id.get_vfd_handle())
            os.replace(path, target)  # the open file follows its new name

    def replay_rows(self, rows, snapshots, every):
        """Append the saved rows of a single run again: rows {name: [value per row]},
        snapshots {"t", "h"} of every `every`-th row (0: none)."""
        k = 0
        for i, t in enumerate(rows["t"]):
            snap = bool(every) and i % every == 0
            values = {name: rows[name][i] for name in DIAGNOSTICS + INTERVENTIONS}
            self.append_row(t, values, snapshots["h"][k] if snap else None, snap)
            k += snap

    def append_row(self, t, values, h, snapshot):
        """One save of a single run: diagnostics, interventions and maybe a snapshot."""
        if self.file is None:
            return
        _append(self.file["diagnostics/t"], t)
        self._wall([t], [values["wall_gap"]], [self.first])
        for name in DIAGNOSTICS:
            _append(self.file["diagnostics"][name], values[name])
        for name in INTERVENTIONS:
            _append(self.file["interventions"][name], values[name])
        if snapshot:
            _append(self.file["snapshots/t"], t)
            _append(self.file["snapshots/h"], h)
        self.file.flush()

    def ensemble(self, runs):
        """Rewrite the ensemble groups from the realizations done (run.Record of each)."""
        if self.file is None:
            return
        f = self.file
        m = len(runs)
        rows = [r.rows for r in runs]
        e = f["ensemble"]
        gaps = np.array([r["wall_gap"] for r in rows])
        self._wall(rows[0]["t"], gaps.min(axis=0),
                   [runs[i].realization for i in gaps.argmin(axis=0)])
        for name in DIAGNOSTICS:
            stack = np.array([r[name] for r in rows])
            _replace(e, name, stack, f"{DESCRIPTIONS[name]}, one row per realization")
            _replace(e, f"{name}_mean", stack.mean(axis=0), f"ensemble mean of {name}")
            with np.errstate(invalid="ignore"):  # wall_gap is inf on periodic grids
                sem = stack.std(axis=0, ddof=1) / np.sqrt(m) if m > 1 else \
                    np.full(stack.shape[1:], np.nan)
            _replace(e, f"{name}_sem", sem, f"standard error of the mean of {name}")
        snaps = np.array([r.snapshots["h"] for r in runs])
        _replace(e, "h_mean", snaps.mean(axis=0), "ensemble mean of h at /snapshots/t")
        _replace(e, "realization", np.array([r.realization for r in runs]),
                 "index of each realization (row of the [M, nt] datasets)")
        d = f["diagnostics"]
        _replace(d, "t", rows[0]["t"], DESCRIPTIONS["t"])
        for name in DIAGNOSTICS:
            _replace(d, name, np.mean([r[name] for r in rows], axis=0),
                     f"ensemble mean of {DESCRIPTIONS[name]}")
        for name in INTERVENTIONS:
            stack = np.array([r[name] for r in rows])
            _replace(e, name, stack, f"{DESCRIPTIONS[name]}, one row per realization")
            _replace(f["interventions"], name, stack.sum(axis=0),
                     f"{DESCRIPTIONS[name]}, summed over the realizations")
        if f["snapshots/t"].shape[0] == 0:
            first = runs[0].snapshots
            _replace(f["snapshots"], "t", np.array(first["t"]), DESCRIPTIONS["t"])
            _replace(f["snapshots"], "h", np.array(first["h"]),
                     f"{DESCRIPTIONS['h']}, realization {runs[0].realization}")
        f.attrs["realizations_done"] = m
        f.flush()

    def _wall(self, t, gaps, realizations):
        """Record the first row whose wall gap is below -blister_wall_gap (attribute
        wall_contact), once; an ensemble rewrite records the earliest over its members."""
        close = np.flatnonzero(np.asarray(gaps, dtype=float) < self.wall_gap)
        if not close.size or "wall_contact" in self.file.attrs:
            return
        k = close[0]
        self.file.attrs["wall_contact"] = wall_message(t[k], realizations[k], gaps[k],
                                                       self.wall_gap)

    def close(self, status):
        """Set the status and close; a 2D file gets its XDMF description beside it."""
        if self.file is None:
            return
        f = self.file
        f.attrs["status"] = status
        dim = len(f["grid"])
        f.close()
        self.file = None
        if dim == 2:
            write_xdmf(self.path)


def xdmf(path):
    """The XDMF 3 text that describes the snapshots of the 2D output `path` for ParaView or
    VisIt: a temporal collection of rectilinear grids (/grid/x, /grid/y), one per snapshot
    time, with h (and the ensemble's h_mean) as hyperslabs of the HDF5 datasets."""
    with h5py.File(path, "r") as f:
        nx, ny = f["grid/x"].shape[0], f["grid/y"].shape[0]
        times = f["snapshots/t"][()]
        fields = [name for name in ("snapshots/h", "ensemble/h_mean") if name in f and
                  f[name].ndim == 3 and f[name].shape[0] == times.size]
        shapes = {name: f[name].shape for name in fields}
    name = os.path.basename(path)

    def hdf(dataset, dims):
        return (f'<DataItem Dimensions="{dims}" NumberType="Float" Precision="8" '
                f'Format="HDF">{name}:/{dataset}</DataItem>')

    lines = ['<?xml version="1.0" ?>', '<Xdmf Version="3.0">', ' <Domain>',
             '  <Grid Name="snapshots" GridType="Collection" CollectionType="Temporal">']
    for k, t in enumerate(times):
        lines += [f'   <Grid Name="snapshot {k}" GridType="Uniform">',
                  f'    <Time Value="{t:.17g}"/>',
                  f'    <Topology TopologyType="2DRectMesh" Dimensions="{ny} {nx}"/>',
                  '    <Geometry GeometryType="VXVY">',
                  f'     {hdf("grid/x", nx)}', f'     {hdf("grid/y", ny)}', '    </Geometry>']
        for field in fields:
            ns = shapes[field][0]
            lines += [f'    <Attribute Name="{field.split("/")[-1]}" AttributeType="Scalar" '
                      'Center="Node">',
                      f'     <DataItem ItemType="HyperSlab" Dimensions="{ny} {nx}" '
                      'Type="HyperSlab">',
                      f'      <DataItem Dimensions="3 3" Format="XML">{k} 0 0 1 1 1 1 {ny} {nx}'
                      '</DataItem>',
                      f'      {hdf(field, f"{ns} {ny} {nx}")}', '     </DataItem>',
                      '    </Attribute>']
        lines.append('   </Grid>')
    lines += ['  </Grid>', ' </Domain>', '</Xdmf>', '']
    return "\n".join(lines)


def write_xdmf(path):
    """Write xdmf(path) to PATH with .xmf for .h5 (atomically: a reader never sees half)."""
    target = os.path.splitext(path)[0] + ".xmf"
    with open(target + ".tmp", "w") as fh:
        fh.write(xdmf(path))
    os.replace(target + ".tmp", target)
    return target
