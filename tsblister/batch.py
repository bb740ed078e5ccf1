"""Batched ensembles of the exact schemes: B members advance together in one set of numpy
arrays (steppers/metropolis.py, steppers/midpoint.py), the ranks share out the members,
rank 0 writes.

Member k of a batch is realization k of the ensemble with its own random stream, so it
equals a single run of realization k whatever the batch size or the rank count. The rows,
snapshots and interventions of every member are kept as for the TS path and written by
output.Output; a checkpoint (every -blister_checkpoint_steps steps, after
-blister_checkpoint_seconds, on a signal, or at
-blister_stop_at) holds the current batches of all ranks and the members already done.
"""

import time

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from . import checkpoint as ckpt
from .diagnostics import Diagnostics
from .grid import Grid
from .lattice import Lattice
from .model import Blister
from .noise import noise_level
from .options import InputError
from .output import replay
from .simulation import _SIGNAL, Interrupted, RunStopped
from .steppers.metropolis import Metropolis
from .steppers.midpoint import Midpoint
from .trackers import DIAGNOSTICS, INTERVENTIONS, WallWatch, save_times

FORMAT = "tsblister-batch-checkpoint-1"


class BatchEnsemble:
    """The realizations of a noisy run, integrated in batches by the Metropolis scheme."""

    def __init__(self, comm, params):
        self.params, self.comm = params, comm.tompi4py()
        self.grid = grid = Grid(PETSc.COMM_SELF, params["dim"], params["L"], params["bc"],
                                default_nodes=201 if params["dim"] == 1 else 81)
        self.lattice = lat = Lattice(grid.sizes, grid.spacing, grid.periodic)
        h0 = Blister(grid, params).initial_height().ravel()
        self.h_start, self.h_fixed = h0.copy(), h0[~lat.free]
        self.level = noise_level(params)
        kind = Midpoint if params["noise_scheme"] == "midpoint" else Metropolis
        self.scheme = kind(lat, params, self.h_fixed, params["dt"])
        self.diagnostics = Diagnostics.of(grid, params)
        self.watch = WallWatch(params, RunStopped, self.comm)
        times = save_times(params)
        self.save_steps = np.round(times / params["dt"]).astype(int)
        self.n_end = int(self.save_steps[-1])
        self.last = time.monotonic()  # of the last checkpoint

    # ----- per-member diagnostics -----
    def full(self, h_free):
        """Heights on every node (members, nodes) from the free-node values."""
        out = np.tile(self.h_start, (h_free.shape[0], 1))
        out[:, self.lattice.free] = h_free
        return out

    # ----- running -----
    def members(self):
        """This rank's realizations, in rounds of at most -blister_batch members."""
        p = self.params
        everyone = p["realization_first"] + np.arange(p["realizations"])
        mine = everyone[self.comm.rank::self.comm.size]
        rounds = -(-p["realizations"] // (self.comm.size * p["batch"]))
        return [mine[k * p["batch"]:(k + 1) * p["batch"]] for k in range(rounds)]

    def run(self, output, options_text, resume=None, progress=True):
        """Run every round; rank 0 writes each finished round (and keeps them, for the
        checkpoints). Raises Interrupted."""
        p = self.params
        runs = [] if resume is None else resume["runs"]
        started = time.perf_counter()
        rounds = self.members()
        first_round = 0 if resume is None else resume["round"]
        for k in range(first_round, len(rounds)):
            state = resume["batch"] if resume is not None and k == first_round else None
            done = self._round(k, rounds[k], output, runs, options_text, state, started,
                               progress)
            gathered = self.comm.gather(done, root=0)
            if self.comm.rank == 0:
                runs = sorted(runs + [r for g in gathered for r in g],
                              key=lambda r: r["realization"])
                if p["realizations"] > 1:
                    output.ensemble(runs)

    def _round(self, k, realizations, output, runs, options_text, state, started, progress):
        p, scheme = self.params, self.scheme
        stream = output if p["realizations"] == 1 else None
        if state is None:
            h = np.tile(self.h_start[self.lattice.free], (len(realizations), 1))
            n, rows = 0, {key: [] for key in ("t",) + DIAGNOSTICS + INTERVENTIONS}
            snaps = [{"t": [], "h": []} for _ in realizations]
            counts = np.zeros((2, len(realizations)), dtype=np.int64)
            self._record(0, h, rows, snaps, counts, stream, realizations)
        else:
            h, n, rows, snaps, counts = state
        lin = scheme.linearization(h)
        mask = (1 << self.level) - 1
        next_save = int(np.searchsorted(self.save_steps, n, side="right"))
        while n < self.n_end:
            xi, zeta, u = scheme.inputs(realizations, n >> self.level, self.level, n & mask)
            h, lin, accepted, positive = scheme.step(h, lin, xi, zeta, u)
            counts[0] += ~accepted
            counts[1] += ~positive
            n += 1
            if next_save < len(self.save_steps) and n == self.save_steps[next_save]:
                self._record(n, h, rows, snaps, counts, stream, realizations)
                next_save += 1
                if progress and self.comm.rank == 0 and not p["quiet"] and len(realizations):
                    print(f"t={n * p['dt']:.4e} round {k + 1}: <R>={np.mean(rows['R'][-1]):.5g}"
                          f" <front>={np.mean(rows['front'][-1]):.5g}"
                          f" accepted={1 - counts[0].sum() / max(n * len(realizations), 1):.3f}"
                          f" wall={time.perf_counter() - started:.1f}s", flush=True)
            self._maybe_checkpoint(k, n, h, rows, snaps, counts, realizations, runs,
                                   options_text, output)
        return [{"realization": int(r), "snapshots": snaps[i],
                 "rows": {key: np.array([row[i] for row in rows[key]]) for key in rows}}
                for i, r in enumerate(realizations)]

    def _record(self, n, h_free, rows, snaps, counts, stream, realizations):
        p = self.params
        full = self.full(h_free)
        shape = tuple(reversed(self.grid.sizes))
        values = self.diagnostics(full.reshape((len(full),) + shape))
        # every rank sees every member's wall gap, so that all act alike
        seen = self.comm.allgather((list(realizations), list(values["wall_gap"])))
        self.watch(n * p["dt"], [r for who, _ in seen for r in who],
                   [g for _, gaps in seen for g in gaps])
        zero = np.zeros(len(full))
        values.update(limited_faces=zero, snes_failures=zero, step_rejections=zero,
                      rejections=counts[0].astype(float), nonpositive=counts[1].astype(float))
        rows["t"].append(np.full(len(full), n * p["dt"]))
        for key in DIAGNOSTICS + INTERVENTIONS:
            rows[key].append(np.array(values[key]))
        index = len(rows["t"]) - 1
        snap = p["snapshot_every"] and index % p["snapshot_every"] == 0
        if snap:
            for i, s in enumerate(snaps):
                s["t"].append(n * p["dt"])
                s["h"].append(full[i].reshape(shape))
        if stream is not None and len(full):
            one = {key: value[0] for key, value in values.items()}
            stream.append_row(n * p["dt"], one, full[0].reshape(shape) if snap else None, snap)

    def replay(self, resume):
        """output.replay of the checkpoint `resume` (BatchEnsemble.read); a single run's rows
        are those of member 0 of rank 0's batch."""
        _, _, rows, snaps, _ = resume["batch"]
        first = {key: [row[0] for row in value] for key, value in rows.items()} \
            if snaps else {"t": []}
        return replay(self.params, resume["runs"], first, snaps[0] if snaps else None)

    # ----- checkpoints -----
    def _maybe_checkpoint(self, k, n, h, rows, snaps, counts, realizations, runs,
                          options_text, output):
        """Write the checkpoint when due: every -blister_checkpoint_steps steps, after
        -blister_checkpoint_seconds of wall time (any rank's clock), at -blister_stop_at or
        on a signal. The scheme keeps no history, so where it is written changes nothing."""
        p = self.params
        clock = p["checkpoint_seconds"] and time.monotonic() - self.last >= p["checkpoint_seconds"]
        flags = np.array([_SIGNAL["number"], int(bool(clock))])
        self.comm.Allreduce(MPI.IN_PLACE, flags, op=MPI.MAX)  # every rank acts alike
        signalled, clock = int(flags[0]), bool(flags[1])
        stop = p["stop_at"] > 0 and n * p["dt"] >= p["stop_at"] * (1 - 1e-12) and n < self.n_end
        due = (p["checkpoint_steps"] and n % p["checkpoint_steps"] == 0) or clock
        if p["checkpoint"] and n < self.n_end and (due or stop or signalled):
            self.write(p["checkpoint"], k, n, h, rows, snaps, counts, realizations, runs,
                       options_text, output.restarts)
            self.last = time.monotonic()
        if stop or signalled:
            why = f"signal {signalled}" if signalled else f"-blister_stop_at {p['stop_at']:g}"
            raise Interrupted(f"round {k + 1} stopped at t={n * p['dt']:.6e} after {n} steps "
                              f"({why})", bool(signalled))

    def write(self, path, k, n, h, rows, snaps, counts, realizations, runs, options_text,
              restarts):
        """Collective: gather every rank's batch and write one checkpoint atomically."""
        mine = {"realizations": np.asarray(realizations), "h": h, "counts": counts,
                "rows": {key: np.array(v) for key, v in rows.items()},
                "snapshots": [np.array(s["h"]) for s in snaps], "snapshot_t": snaps and snaps[0]["t"]}
        everyone = self.comm.gather(mine, root=0)
        if self.comm.rank != 0:
            return
        tmp = path + ".tmp"
        with ckpt.create(tmp) as f:
            f.attrs.update(format=FORMAT, tsblister_version=ckpt.__version__, round=k, step=n,
                           options=options_text, restarts=restarts,
                           ranks=self.comm.size)
            ident = f.create_group("identity")
            for key, value in ckpt.identity(self.params, self.grid).items():
                ident.attrs[key] = value
            for r, part in enumerate(everyone):
                g = f.create_group(f"rank{r:05d}")
                g["realizations"], g["h"], g["counts"] = part["realizations"], part["h"], \
                    part["counts"]
                g["snapshot_t"] = np.asarray(part["snapshot_t"] or [], dtype=float)
                for key, value in part["rows"].items():
                    g[f"rows/{key}"] = value
                for i, s in enumerate(part["snapshots"]):
                    g[f"snapshots/{i:06d}"] = s
            ckpt.write_runs(f.create_group("ensemble_state"), runs)
        ckpt.seal_and_replace(tmp, path)

    def read(self, path):
        """Read a batch checkpoint (rank 0) and hand each rank its batch. The members done
        stay on rank 0, which alone writes them (as in a run without restart)."""
        state, error = None, None
        if self.comm.rank == 0:
            try:
                state = self._read(path)
            except InputError as err:
                error = str(err)
        error = self.comm.bcast(error, root=0)
        if error:
            raise InputError(error)
        parts = self.comm.scatter(state["parts"] if state else None, root=0)
        shared = self.comm.bcast(None if state is None else
                                 {k: v for k, v in state.items() if k not in ("parts", "runs")},
                                 root=0)
        shared["runs"] = state["runs"] if state is not None else []
        h, rows, snaps, counts, realizations = parts
        expected = self.members()[shared["round"]]
        if not np.array_equal(expected, realizations):
            raise InputError(f"-blister_restart: '{path}' was written on {shared['ranks']} "
                             f"ranks with another share of the members; restart on as many")
        shared["batch"] = (h, shared["step"], rows, snaps, counts)
        return shared

    def _read(self, path):
        where = f"-blister_restart: '{path}'"
        f = ckpt.open_checkpoint(path, FORMAT)
        with f:
            try:
                ckpt.check_identity(f, ckpt.identity(self.params, self.grid), where)
                ranks = int(f.attrs["ranks"])
                if ranks != self.comm.size:
                    raise InputError(f"{where}: written on {ranks} ranks, this run has "
                                     f"{self.comm.size}; restart on as many")
                parts = []
                for r in range(ranks):
                    g = f[f"rank{r:05d}"]
                    count = g["h"].shape[0]
                    rows = {key: [row for row in g[f"rows/{key}"][()]] for key in g["rows"]}
                    t = list(g["snapshot_t"][()])
                    snaps = [{"t": list(t), "h": list(g[f"snapshots/{i:06d}"][()])}
                             for i in range(count)]
                    parts.append((g["h"][()], rows, snaps, g["counts"][()],
                                  g["realizations"][()]))
                return {"round": int(f.attrs["round"]), "step": int(f.attrs["step"]),
                        "ranks": ranks, "parts": parts,
                        "restarts": int(f.attrs["restarts"]),
                        "runs": ckpt.read_runs(f["ensemble_state"])}
            except (KeyError, OSError, ValueError, TypeError, IndexError) as err:
                raise InputError(f"{where}: truncated or corrupt ({err})") from None
