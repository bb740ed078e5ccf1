"""`python -m tsblister`: options -> problem -> TS -> trackers -> diagnostics -> file.

Exit status (also in -help and the README): 0 finished (or -help, or stopped at
-blister_stop_at); 2 bad input (one line naming the option or file, nothing written); 3
stopped by a signal, resumable from its checkpoint; 4 the run cannot go on (diverged,
positivity lost, a solver or internal error: one line says why). The output keeps every row
written so far.
"""

import sys

SIGNALLED, CANNOT_GO_ON = 3, 4
BATCHED = ("metropolis", "midpoint")  # noise schemes run by batch.py, without a TS


def _say(rank, text, stream=sys.stderr):
    if rank == 0:
        print(text, file=stream, flush=True)


def _options_text(PETSc):
    lines = []
    for key, value in sorted(PETSc.Options().getAll().items()):
        lines.append(f"-{key}" + ("" if value in (None, "") else f" {value}"))
    return "\n".join(lines)


def console():
    """The `tsblister` command (pyproject's console script): `python -m tsblister`."""
    sys.exit(main(sys.argv))


def _refuse(PETSc, rank, err):
    """One line for bad input, and nothing more: PETSc's list of unused options would list
    every option of the files after it, so it is switched off (a run that goes on keeps it:
    it is how a user learns that, say, -ts_type does nothing for a batched scheme)."""
    _say(rank, f"tsblister: error: {err}")
    PETSc.Options().setValue("options_left", "false")
    return 2


def main(argv):
    from .options import InputError, check_output_path, options_files, read_petsc_options

    try:
        options_files(argv[1:])
    except InputError as err:
        print(f"tsblister: error: {err}", file=sys.stderr)
        return 2

    import petsc4py

    petsc4py.init(argv)
    from petsc4py import PETSc

    rank = PETSc.COMM_WORLD.getRank()
    database = PETSc.Options()
    try:
        params = read_petsc_options(database)
        check_output_path(params["output"])
        return _run(PETSc, params, rank)
    except InputError as err:
        return _refuse(PETSc, rank, err)
    except Exception as err:  # a failure on one rank must not leave the others waiting
        cause = err.__cause__ or err.__context__  # a Python hook's error inside PETSc
        if isinstance(err, PETSc.Error) and cause is not None:
            err = cause
        what = (f"PETSc error code {err.ierr}" if isinstance(err, PETSc.Error) else
                f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}")
        print(f"tsblister: the run cannot go on (rank {rank}): {what}", file=sys.stderr,
              flush=True)
        if PETSc.COMM_WORLD.getSize() > 1:
            PETSc.COMM_WORLD.tompi4py().Abort(CANNOT_GO_ON)
        return CANNOT_GO_ON


def _run(PETSc, params, rank):
    from . import __version__
    from . import checkpoint
    from .ensemble import run_ensemble
    from .options import InputError, help_text
    from .output import Output, replay
    from .simulation import Simulation, catch_signals

    comm = PETSc.COMM_WORLD
    wants_help = PETSc.Options().hasName("help")
    if wants_help:
        _say(rank, help_text(), sys.stdout)
    if params["N"] > 0 and params["noise_scheme"] in BATCHED and not wants_help:
        return _run_batched(PETSc, params, rank)
    world, sim_comm = None, comm
    groups = params["ensemble_groups"]
    if groups > 1:
        if comm.getSize() % groups:
            raise InputError(f"-blister_ensemble_groups: {groups} does not divide the "
                             f"{comm.getSize()} ranks")
        if params["checkpoint"] or params["restart"]:
            raise InputError("-blister_ensemble_groups: checkpoints and restarts need a single "
                             "group (-blister_ensemble_groups 1)")
        world = comm.tompi4py()
        sim_comm = PETSc.Comm(world.Split(rank // (comm.getSize() // groups), rank))
    sim = Simulation(sim_comm, params)
    if wants_help:
        return 0
    resume = None
    if params["restart"]:
        resume = checkpoint.read(params["restart"], sim)

    options_text = _options_text(PETSc)
    metadata = _metadata(PETSc, params, options_text)
    output = Output(params["output"], sim.grid, params, metadata, writer=rank == 0,
                    restarts=0 if resume is None else resume["restarts"] + 1,
                    replay=None if resume is None else replay(
                        params, resume["runs"], resume["tracker"]["rows"],
                        resume["tracker"]["snapshots"]))
    if not params["quiet"]:
        g = sim.grid
        sizes = "x".join(str(n) for n in g.sizes)
        start = "" if resume is None else f" restart=t:{resume['t']:.6e}"
        _say(rank, f"tsblister {__version__}: {g.dim}D {sizes} nodes dx={g.spacing[0]:.4g} "
                   f"bc={params['bc']} mobility={params['mobility']} N={params['N']:g} "
                   f"ts={sim.ts.getType()} realizations={params['realizations']} "
                   f"ranks={comm.getSize()} output={params['output'] or '-'}{start}", sys.stdout)
    catch_signals()
    return _finish(rank, params, output,
                   lambda: run_ensemble(sim, output, params, options_text, resume, world))


def _metadata(PETSc, params, options_text):
    import petsc4py

    from . import __version__

    return {
        "tsblister_version": __version__,
        "petsc_version": "%d.%d.%d" % PETSc.Sys.getVersion(),
        "petsc4py_version": petsc4py.__version__,
        "mpi_ranks": PETSc.COMM_WORLD.getSize(),
        "ensemble_groups": params["ensemble_groups"],
        "options": options_text,
    }


def _run_batched(PETSc, params, rank):
    """Noisy runs of the Metropolis schemes: batched members (batch.py), no TS."""
    from . import __version__
    from .batch import BatchEnsemble
    from .options import InputError
    from .output import Output
    from .simulation import catch_signals

    if params["ensemble_groups"] > 1:
        raise InputError(f"-blister_ensemble_groups: the {params['noise_scheme']} scheme shares "
                         "the members out over the ranks itself; use -blister_ensemble_groups 1")
    ens = BatchEnsemble(PETSc.COMM_WORLD, params)
    resume = None
    if params["restart"]:
        resume = ens.read(params["restart"])
    options_text = _options_text(PETSc)
    output = Output(params["output"], ens.grid, params, _metadata(PETSc, params, options_text),
                    writer=rank == 0,
                    restarts=0 if resume is None else resume["restarts"] + 1,
                    replay=None if resume is None else ens.replay(resume))
    if not params["quiet"]:
        g = ens.grid
        _say(rank, f"tsblister {__version__}: {g.dim}D {'x'.join(map(str, g.sizes))} nodes "
                   f"dx={g.spacing[0]:.4g} bc={params['bc']} N={params['N']:g} "
                   f"scheme={params['noise_scheme']} dt={params['dt']:g} (level {ens.level}) "
                   f"realizations={params['realizations']} batch={params['batch']} "
                   f"ranks={PETSc.COMM_WORLD.getSize()} output={params['output'] or '-'}",
             sys.stdout)
    catch_signals()
    return _finish(rank, params, output,
                   lambda: ens.run(output, options_text, resume, progress=not params["quiet"]))


def _finish(rank, params, output, work):
    """Run `work`; close the output with its status; the exit status."""
    from .simulation import Interrupted, RunStopped

    try:
        work()
    except Interrupted as err:
        saved = f"; checkpoint {params['checkpoint']}" if params["checkpoint"] else ""
        output.close(f"interrupted: {err}{saved}")
        _say(rank, f"tsblister: {err}{saved}; output kept")
        return SIGNALLED if err.signalled else 0
    except RunStopped as err:
        output.close(f"stopped: {err}")
        _say(rank, f"tsblister: the run cannot go on: {err}; output kept")
        return CANNOT_GO_ON
    output.close("finished")
    return 0
