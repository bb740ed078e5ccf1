"""The HDF5 output file: self-describing, written by rank 0, flushed at every save.

Layout
  /diagnostics/{t, mass, H, R, X}   one row per save time (X: [nt] in 1D, [nt, 2] in 2D)
  /snapshots/{t, h}                 h: [nt, nx] or [nt, ny, nx], x fastest
  /grid/{x, y}                      node coordinates
  attributes: every PETSc option of the run ("options", in options-file form), each
  -blister_ parameter under /parameters, versions, rank count, and "status"
  (running, finished, or why the run stopped).
"""

import datetime

import h5py
import numpy as np

DESCRIPTIONS = {
    "t": "time of the row",
    "mass": "int h dx (trapezoidal rule)",
    "H": "max h",
    "R": "second-moment radius of (h - eps)_+",
    "X": "centre of mass of (h - eps)_+ (x[, y])",
    "h": "film height at the nodes, x fastest",
}


def _append(ds, row):
    n = ds.shape[0]
    ds.resize(n + 1, axis=0)
    ds[n] = row


class Output:
    """Rank 0 writes; the other ranks hold a no-op object with the same methods."""

    def __init__(self, path, grid, params, metadata):
        self.file = None
        if not path or grid.da.comm.getRank() != 0:
            return
        f = self.file = h5py.File(path, "w")
        for key, value in metadata.items():
            f.attrs[key] = value
        f.attrs["created"] = datetime.datetime.now(datetime.timezone.utc).isoformat()
        f.attrs["status"] = "running"
        par = f.create_group("parameters")
        for key, value in params.items():
            par.attrs[key] = value
        g = f.create_group("grid")
        for name, n, dx in zip("xy", grid.sizes, grid.spacing):
            g[name] = -grid.L + dx * np.arange(n)
        d = f.create_group("diagnostics")
        shapes = {"t": (), "mass": (), "H": (), "R": (), "X": () if grid.dim == 1 else (2,)}
        for name, shape in shapes.items():
            ds = d.create_dataset(name, shape=(0,) + shape, maxshape=(None,) + shape, dtype="f8")
            ds.attrs["description"] = DESCRIPTIONS[name]
        s = f.create_group("snapshots")
        field = tuple(reversed(grid.sizes))
        s.create_dataset("t", shape=(0,), maxshape=(None,), dtype="f8").attrs["description"] = \
            DESCRIPTIONS["t"]
        s.create_dataset("h", shape=(0,) + field, maxshape=(None,) + field, dtype="f8",
                         chunks=(1,) + field).attrs["description"] = DESCRIPTIONS["h"]

    def diagnostics(self, t, values):
        if self.file is None:
            return
        d = self.file["diagnostics"]
        _append(d["t"], t)
        for name, value in values.items():
            _append(d[name], value)
        self.file.flush()

    def snapshot(self, t, h):
        if self.file is None:
            return
        s = self.file["snapshots"]
        _append(s["t"], t)
        _append(s["h"], h)
        self.file.flush()

    def close(self, status):
        if self.file is None:
            return
        self.file.attrs["status"] = status
        self.file.close()
        self.file = None
