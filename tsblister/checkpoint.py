"""Checkpoints: everything needed to continue a run exactly, written atomically.

A checkpoint (HDF5, written by rank 0 after gathering; memory bound on rank 0: one copy of
the three fields, 24 bytes a node, plus the rows kept so far) holds

  /state/U           h, psi, p in natural order, [ny,] nx, 3
  attributes         t, step, the next dt, the realization, the intervention counts,
                     versions, the options
  /identity          the parameters that must not change across a restart (grid, model,
                     noise, save schedule); a mismatch is refused, naming the first one
  /tracker           the current realization's rows and snapshots so far, the next save
  /ensemble_state    the rows and snapshots of the realizations already done
  restarts           how many restarts the run had: a restart rebuilds the output from
                     this file (output.Output), never from the output a killed run left

It is written to FILE.tmp, sealed with the SHA-256 of its contents in its first 512 bytes (an
HDF5 user block), fsynced and renamed over FILE, so that a crash at any moment leaves the
previous checkpoint intact and a changed byte anywhere is refused. It is read with h5py only
(no pickle, no eval). With noise it is written at a noise-interval boundary, where the theta
step's state is U alone; deterministic runs restart the stepper's history at every multiple
of -blister_checkpoint_steps, written or not (the run that reads it restarts there as well),
so a continued run repeats the uninterrupted one bit for bit on the same rank count.
"""

import hashlib
import os

import h5py
import numpy as np
from petsc4py import PETSc

from . import __version__
from .options import OPTIONS, InputError

FORMAT = "tsblister-checkpoint-1"
IDENTITY = tuple(o.name for o in OPTIONS if o.role in ("model", "stream", "schedule"))
STEP = tuple(o.name for o in OPTIONS if o.role == "step")
HISTORY = tuple(o.name for o in OPTIONS if o.role == "history")


def identity(params, grid):
    """What a restart must not change (options.ROLES), with the grid's node counts."""
    ident = {k: params[k] for k in IDENTITY}
    ident["nodes"] = np.array(grid.sizes)
    ident.update({k: params[k] for k in (STEP if params["N"] > 0 else HISTORY)})
    return ident


def write_runs(group, runs):
    """The finished realizations (rows and snapshots) into an HDF5 group."""
    for i, run in enumerate(runs):
        g = group.create_group(f"{i:06d}")
        g.attrs["realization"] = run["realization"]
        _write_dict(g.create_group("rows"), run["rows"])
        g["snapshot_t"] = np.asarray(run["snapshots"]["t"], dtype=float)
        g["snapshot_h"] = np.asarray(run["snapshots"]["h"], dtype=float)


def read_runs(group):
    return [{"realization": int(group[name].attrs["realization"]),
             "rows": _read_dict(group[name]["rows"]),
             "snapshots": {"t": list(group[name]["snapshot_t"][()]),
                           "h": list(group[name]["snapshot_h"][()])}}
            for name in sorted(group)]


USERBLOCK = 512  # the file's first bytes, before the HDF5 data: the seal
SEAL = b"tsblister-checkpoint-sha256:"


def create(tmp):
    """A new checkpoint file, with room for its seal."""
    return h5py.File(tmp, "w", userblock_size=USERBLOCK)


def _digest(fh):
    fh.seek(USERBLOCK)
    digest = hashlib.sha256()
    for chunk in iter(lambda: fh.read(1 << 20), b""):
        digest.update(chunk)
    return digest.hexdigest().encode()


def seal_and_replace(tmp, path):
    """Write the SHA-256 of the closed checkpoint `tmp` into its first bytes, fsync it and
    rename it over `path`: a restart then refuses a file with any byte changed."""
    with open(tmp, "r+b") as fh:
        seal = (SEAL + _digest(fh)).ljust(USERBLOCK, b"\0")
        fh.seek(0)
        fh.write(seal)
        fh.flush()
        os.fsync(fh.fileno())
    replace(tmp, path)


def replace(tmp, path):
    """Rename the fsynced `tmp` over `path` and fsync the folder: atomic on POSIX."""
    os.replace(tmp, path)
    folder = os.open(os.path.dirname(os.path.abspath(path)), os.O_RDONLY)
    try:
        os.fsync(folder)
    finally:
        os.close(folder)


def open_checkpoint(path, fmt, versions=()):
    """Open a checkpoint of format `fmt` written by this tsblister (and by the `versions`,
    (attribute, value) pairs); InputError names what is wrong."""
    where = f"-blister_restart: '{path}'"
    if not os.path.isfile(path):
        raise InputError(f"{where}: no such file")
    with open(path, "rb") as fh:
        head = fh.read(USERBLOCK)
        if not head.startswith(SEAL):
            raise InputError(f"{where}: not a sealed tsblister checkpoint")
        if head[len(SEAL):len(SEAL) + 64] != _digest(fh):
            raise InputError(f"{where}: corrupt (its SHA-256 does not match its contents)")
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise InputError(f"{where}: not a readable HDF5 checkpoint ({err.__class__.__name__})") \
            from None
    try:
        if f.attrs.get("format") != fmt:
            raise InputError(f"{where}: not a tsblister checkpoint of format {fmt}")
        for key, mine in (("tsblister_version", __version__),) + tuple(versions):
            if f.attrs.get(key) != mine:
                raise InputError(f"{where}: written by {key.split('_')[0]} "
                                 f"{f.attrs.get(key)}, this is {mine}")
    except InputError:
        f.close()
        raise
    return f


def check_identity(f, mine, where):
    """Refuse a checkpoint whose identity differs from this run's, naming the first key."""
    stored = f["identity"].attrs
    for key, value in mine.items():
        theirs = stored.get(key)
        if theirs is None or not np.array_equal(np.asarray(theirs), np.asarray(value)):
            label = "-da_grid_x/-da_grid_y" if key == "nodes" else f"-blister_{key}"
            raise InputError(f"{where}: {label} is {value} here but {theirs} in the checkpoint")


def _petsc_version():
    return "%d.%d.%d" % PETSc.Sys.getVersion()


def _write_dict(group, rows):
    for key, value in rows.items():
        group[key] = np.asarray(value, dtype=float)


def write(path, sim, ts, tracker, runs, restarts, options_text):
    """Collective: gather the state and write the checkpoint atomically on rank 0."""
    U = sim.grid.natural_gather(ts.getSolution())
    counters = sim.counters()
    if sim.grid.da.comm.getRank() != 0:
        return
    tmp = path + ".tmp"
    with create(tmp) as f:
        f.attrs["format"] = FORMAT
        f.attrs["tsblister_version"] = __version__
        f.attrs["petsc_version"] = _petsc_version()
        f.attrs["t"] = ts.getTime()
        f.attrs["step"] = ts.getStepNumber()
        f.attrs["dt"] = ts.getTimeStep()
        f.attrs["realization"] = sim.realization
        f.attrs["options"] = options_text
        f.attrs["restarts"] = restarts
        for key, value in counters.items():
            f.attrs[f"count_{key}"] = value
        ident = f.create_group("identity")
        for key, value in identity(sim.params, sim.grid).items():
            ident.attrs[key] = value
        f["state/U"] = U
        tr = f.create_group("tracker")
        tr.attrs["next"] = tracker.next
        _write_dict(tr.create_group("rows"), tracker.arrays())
        tr["snapshot_t"] = np.asarray(tracker.snapshots["t"], dtype=float)
        tr["snapshot_h"] = np.asarray(tracker.snapshots["h"], dtype=float).reshape(
            (-1,) + U.shape[:-1])
        write_runs(f.create_group("ensemble_state"), runs)
    seal_and_replace(tmp, path)


def _read_dict(group):
    return {key: group[key][()] for key in group}


def read(path, sim):
    """Read and check a checkpoint on rank 0; InputError names what is wrong. Only rank 0
    keeps the fields and the snapshots (scatter_state hands each rank its part of U; the
    other ranks never hold snapshots): the others get the scalars and rows alone."""
    comm = sim.grid.da.comm.tompi4py()
    state, error = None, None
    if comm.rank == 0:
        try:
            state = _read(path, sim)
        except InputError as err:
            error = str(err)
    error = comm.bcast(error, root=0)
    if error:
        raise InputError(error)
    lean = None if state is None else dict(
        state, U=None, tracker=_without_fields(state["tracker"]),
        runs=[_without_fields(run) for run in state["runs"]])
    lean = comm.bcast(lean, root=0)
    return state if comm.rank == 0 else lean


def _without_fields(part):
    """A tracker state or finished run as a rank other than 0 holds it: no snapshot fields."""
    snaps = part["snapshots"]
    return dict(part, snapshots={"t": list(snaps["t"]), "h": [None] * len(snaps["h"])})


def _read(path, sim):
    where = f"-blister_restart: '{path}'"
    f = open_checkpoint(path, FORMAT, (("petsc_version", _petsc_version()),))
    with f:
        try:
            check_identity(f, identity(sim.params, sim.grid), where)
            U = f["state/U"][()]
            tr = f["tracker"]
            tracker = {"next": int(tr.attrs["next"]), "rows": _read_dict(tr["rows"]),
                       "snapshots": {"t": list(tr["snapshot_t"][()]),
                                     "h": list(tr["snapshot_h"][()])}}
            runs = read_runs(f["ensemble_state"])
            return {"t": float(f.attrs["t"]), "step": int(f.attrs["step"]),
                    "dt": float(f.attrs["dt"]), "realization": int(f.attrs["realization"]),
                    "restarts": int(f.attrs["restarts"]),
                    "counters": {k[len("count_"):]: int(v) for k, v in f.attrs.items()
                                 if k.startswith("count_")},
                    "U": U, "tracker": tracker, "runs": runs}
        except (KeyError, OSError, ValueError, TypeError, IndexError) as err:
            raise InputError(f"{where}: truncated or corrupt ({err})") from None


def scatter_state(sim, U_natural, U):
    """Put the natural-ordered fields of rank 0 into the global Vec U."""
    da = sim.grid.da
    nat = da.createNaturalVec()
    scatter, seq = PETSc.Scatter.toZero(nat)
    if da.comm.getRank() == 0:
        seq.getArray()[:] = np.asarray(U_natural).ravel()
    scatter.scatter(seq, nat, PETSc.InsertMode.INSERT, PETSc.ScatterMode.REVERSE)
    da.naturalToGlobal(nat, U)
    for obj in (scatter, seq, nat):
        obj.destroy()
