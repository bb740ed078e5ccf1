"""Checkpoints: everything needed to continue a run exactly, one format for every stepper,
written atomically.

A checkpoint (HDF5, written by rank 0 of the stepper's ranks after gathering) holds

  attributes         the stepper's kind, the round, t, step, versions, the options, the
                     rank count, restarts (how many restarts the run had: a restart
                     rebuilds the output from this file, output.Output, never from the
                     output a killed run left)
  /identity          the parameters that must not change across a restart (grid, model,
                     noise, save schedule); a mismatch is refused, naming the first one
  /partNNNNN         one part per reporting rank (a TS run: one, its member gathered to
                     rank 0; a batched run: one a rank, its own members):
    realizations     the round's members
    rows/NAME        [saves so far, members(, 2)], the driver's rows; attribute next: the
                     next save
    snapshot_t, snapshot_h   [ns], [members, ns, [ny,] nx]
    state/NAME       the stepper's arrays (TS: U, h psi p in natural order; batched: h
                     on the free nodes, the rejection counts), with its scalars as
                     attributes (t, step, dt, the intervention counts)
  /ensemble_state    the records of the realizations already done

It is written to FILE.tmp, sealed with the SHA-256 of its contents in its first 512 bytes (an
HDF5 user block), fsynced and renamed over FILE, so that a crash at any moment leaves the
previous checkpoint intact and a changed byte anywhere is refused. It is read with h5py only
(no pickle, no eval). It is written where the stepper's state is its arrays alone: with
noise at a noise-interval boundary; deterministic TS runs restart the stepper's history at
every multiple of -blister_checkpoint_steps, written or not (the run that reads it
restarts there as well), so a continued run repeats the uninterrupted one bit for bit on
the same rank count (a TS run may restart on another, to solver tolerance).
"""

import hashlib
import os

import h5py
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from . import __version__
from .options import BY_NAME, OPTIONS, InputError

FORMAT = "tsblister-checkpoint-2"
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
    """The finished realizations (run.Record: rows and snapshots) into an HDF5 group."""
    for i, run in enumerate(runs):
        g = group.create_group(f"{i:06d}")
        g.attrs["realization"] = run.realization
        _write_dict(g.create_group("rows"), run.rows)
        g["snapshot_t"] = np.asarray(run.snapshots["t"], dtype=float)
        g["snapshot_h"] = np.asarray(run.snapshots["h"], dtype=float)


def read_runs(group):
    from .run import Record

    runs = [Record(int(group[name].attrs["realization"]), _read_dict(group[name]["rows"]),
                   {"t": list(group[name]["snapshot_t"][()]),
                    "h": list(group[name]["snapshot_h"][()])})
            for name in sorted(group)]
    for run in runs:
        _pad(run.rows)
    return runs


def _pad(rows):
    """NaN rows for what a checkpoint written before it was recorded lacks (the moves,
    R_excess)."""
    for key in ("moves", "R_excess"):
        rows.setdefault(key, [np.full(np.shape(t), np.nan) for t in rows["t"]])
    return rows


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
        option = BY_NAME.get(key.lower())
        if theirs is None and option is not None and \
                np.array_equal(np.asarray(value), np.asarray(option.default)):
            continue  # an option newer than the checkpoint, at its default
        if theirs is None or not np.array_equal(np.asarray(theirs), np.asarray(value)):
            label = "-da_grid_x/-da_grid_y" if key == "nodes" else f"-blister_{key}"
            raise InputError(f"{where}: {label} is {value} here but {theirs} in the checkpoint")


def _petsc_version():
    return "%d.%d.%d" % PETSc.Sys.getVersion()


def _write_dict(group, rows):
    for key, value in rows.items():
        group[key] = np.asarray(value)


def _read_dict(group):
    return {key: group[key][()] for key in group}


def write(path, run):
    """Collective over the stepper's ranks: gather the parts of the round (run.Run) and
    write the checkpoint atomically on rank 0."""
    s = run.stepper
    state = s.state()
    part = None
    if run.reports and state is not None:
        field = tuple(reversed(s.grid.sizes))
        times = run.snaps[0]["t"] if run.snaps else []
        part = dict(state, realizations=np.array(run.members, dtype=int), next=run.next,
                    rows={key: np.array(v) for key, v in run.rows.items()},
                    snapshot_t=np.asarray(times, dtype=float),
                    snapshot_h=np.asarray([kept["h"] for kept in run.snaps], dtype=float)
                    .reshape((len(run.snaps), len(times)) + field))
    parts = s.comm.gather(part, root=0)
    if s.comm.rank != 0:
        return
    tmp = path + ".tmp"
    with create(tmp) as f:
        f.attrs.update(format=FORMAT, tsblister_version=__version__,
                       petsc_version=_petsc_version(), stepper=s.kind, round=run.k, t=s.time,
                       step=s.step, options=run.options_text, restarts=run.restarts,
                       ranks=s.comm.size)
        ident = f.create_group("identity")
        for key, value in identity(run.params, s.grid).items():
            ident.attrs[key] = value
        for i, part in enumerate(p for p in parts if p is not None):
            g = f.create_group(f"part{i:05d}")
            g.attrs.update(part["attrs"])
            g.attrs["next"] = part["next"]
            g["realizations"] = part["realizations"]
            _write_dict(g.create_group("state"), part["arrays"])
            _write_dict(g.create_group("rows"), part["rows"])
            g["snapshot_t"], g["snapshot_h"] = part["snapshot_t"], part["snapshot_h"]
        write_runs(f.create_group("ensemble_state"), run.runs)
    seal_and_replace(tmp, path)


def read(path, stepper, params):
    """Read and check a checkpoint on rank 0 of the stepper's ranks; InputError names what
    is wrong. Each rank gets its part: a shared stepper's (TS) goes whole to rank 0 and
    as its scalars alone to the others (scatter_state hands them their share of U); a
    batched stepper's parts go one to a rank. The records done stay on rank 0, which alone
    writes them. Returns {"round", "restarts", "part", "runs"}."""
    comm = stepper.comm
    state, error = None, None
    if comm.rank == 0:
        try:
            state = _read(path, stepper, params)
        except InputError as err:
            error = str(err)
    error = comm.bcast(error, root=0)
    if error:
        raise InputError(error)
    if stepper.shared:
        lean = None if state is None else {k: state["parts"][0][k]
                                           for k in ("attrs", "realizations")}
        lean = comm.bcast(lean, root=0)
        part = state["parts"][0] if comm.rank == 0 else dict(lean, arrays={})
    else:
        part = comm.scatter(state["parts"] if state else None, root=0)
    head = comm.bcast(None if state is None else {k: state[k] for k in ("round", "restarts")},
                      root=0)
    rounds = stepper.rounds()
    mine = head["round"] < len(rounds) and \
        np.array_equal(rounds[head["round"]], part["realizations"])
    if not comm.allreduce(mine, op=MPI.LAND):
        raise InputError(f"-blister_restart: '{path}': written with another share of the "
                         f"members over the ranks; restart as it was run")
    return dict(head, part=part, runs=state["runs"] if state is not None else [])


def _read(path, stepper, params):
    where = f"-blister_restart: '{path}'"
    f = open_checkpoint(path, FORMAT, (("petsc_version", _petsc_version()),))
    with f:
        try:
            check_identity(f, identity(params, stepper.grid), where)
            if f.attrs["stepper"] != stepper.kind:
                raise InputError(f"{where}: written by the {f.attrs['stepper']} stepper, this "
                                 f"run's is {stepper.kind}")
            ranks = int(f.attrs["ranks"])
            if not stepper.shared and ranks != stepper.comm.size:
                raise InputError(f"{where}: written on {ranks} ranks, this run has "
                                 f"{stepper.comm.size}; restart on as many")
            parts = []
            for name in sorted(k for k in f if k.startswith("part")):
                g = f[name]
                members = g["realizations"][()]
                times, kept = list(g["snapshot_t"][()]), g["snapshot_h"][()]
                parts.append({"attrs": dict(g.attrs), "realizations": members,
                              "arrays": _read_dict(g["state"]),
                              "rows": _pad({key: list(g["rows"][key][()])
                                             for key in g["rows"]}),
                              "snapshots": [{"t": list(times), "h": list(kept[i])}
                                            for i in range(len(members))]})
            if len(parts) != (1 if stepper.shared else ranks):
                raise InputError(f"{where}: truncated or corrupt ({len(parts)} parts)")
            return {"round": int(f.attrs["round"]), "restarts": int(f.attrs["restarts"]),
                    "parts": parts, "runs": read_runs(f["ensemble_state"])}
        except (KeyError, OSError, ValueError, TypeError, IndexError) as err:
            raise InputError(f"{where}: truncated or corrupt ({err})") from None


def scatter_state(grid, U_natural, U):
    """Put the natural-ordered fields of rank 0 into the global Vec U (collective)."""
    da = grid.da
    nat = da.createNaturalVec()
    scatter, seq = PETSc.Scatter.toZero(nat)
    if da.comm.getRank() == 0:
        seq.getArray()[:] = np.asarray(U_natural).ravel()
    scatter.scatter(seq, nat, PETSc.InsertMode.INSERT, PETSc.ScatterMode.REVERSE)
    da.naturalToGlobal(nat, U)
    for obj in (scatter, seq, nat):
        obj.destroy()
