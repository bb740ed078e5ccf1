"""`python -m tsblister`: options -> stepper (problem, TS or batch) -> run (schedule,
diagnostics, checkpoints) -> file.

Exit status (also in -help and the README): 0 finished (or -help, or stopped at
-blister_stop_at); 2 bad input (one line naming the option or file, nothing written); 3
stopped by a signal, resumable from its checkpoint; 4 the run cannot go on (diverged,
positivity lost, a solver or internal error: one line says why). The output keeps every row
written so far.
"""

import sys

SIGNALLED, CANNOT_GO_ON = 3, 4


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
    from .options import InputError, help_text
    from .output import Output, replay
    from .run import Run
    from .schedule import catch_signals
    from .steppers import batched, make_stepper

    comm = PETSc.COMM_WORLD
    if PETSc.Options().hasName("help"):
        from .steppers.ts import TSStepper

        _say(rank, help_text(), sys.stdout)
        TSStepper(comm, params)  # PETSc's help of the TS, SNES, KSP and PC options follows
        return 0
    world, group_comm, group = None, comm, (0, 1)
    groups = params["ensemble_groups"]
    if groups > 1:
        if batched(params):
            raise InputError(f"-blister_ensemble_groups: the {params['noise_scheme']} scheme "
                             "shares the members out over the ranks itself; use "
                             "-blister_ensemble_groups 1")
        if comm.getSize() % groups:
            raise InputError(f"-blister_ensemble_groups: {groups} does not divide the "
                             f"{comm.getSize()} ranks")
        if params["checkpoint"] or params["restart"]:
            raise InputError("-blister_ensemble_groups: checkpoints and restarts need a single "
                             "group (-blister_ensemble_groups 1)")
        world = comm.tompi4py()
        color = rank // (comm.getSize() // groups)
        group_comm, group = PETSc.Comm(world.Split(color, rank)), (color, groups)
    stepper = make_stepper(group_comm, params, group)
    resume = None
    if params["restart"]:
        resume = checkpoint.read(params["restart"], stepper, params)
    options_text = _options_text(PETSc)
    output = Output(params["output"], stepper.grid, params,
                    _metadata(PETSc, params, options_text), writer=rank == 0,
                    restarts=0 if resume is None else resume["restarts"] + 1,
                    replay=None if resume is None else replay(params, resume))
    if not params["quiet"]:
        g = stepper.grid
        start = "" if resume is None else f" restart=t:{resume['part']['attrs']['t']:.6e}"
        _say(rank, f"tsblister {__version__}: {g.dim}D {'x'.join(map(str, g.sizes))} nodes "
                   f"dx={g.spacing[0]:.4g} bc={params['bc']} N={params['N']:g} "
                   f"{stepper.describe()} realizations={params['realizations']} "
                   f"ranks={comm.getSize()} output={params['output'] or '-'}{start}", sys.stdout)
    catch_signals()
    run = Run(stepper, params, output, options_text, world, resume)
    return _finish(rank, params, output, run.execute)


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


def _finish(rank, params, output, work):
    """Run `work`; close the output with its status; the exit status."""
    from .run import Interrupted, RunStopped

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
