"""`python -m tsblister`: options -> problem -> TS -> trackers -> diagnostics -> file.

Exit status: 0 finished (or -help), 2 bad input (one line, nothing written), 3 the run
could not go on (it says why; the output keeps every row written so far).
"""

import sys


def _say(rank, text, stream=sys.stderr):
    if rank == 0:
        print(text, file=stream, flush=True)


def _options_text(PETSc):
    lines = []
    for key, value in sorted(PETSc.Options().getAll().items()):
        lines.append(f"-{key}" + ("" if value in (None, "") else f" {value}"))
    return "\n".join(lines)


def _reason_name(PETSc, reason):
    names = {v: k for k, v in vars(PETSc.TS.ConvergedReason).items() if isinstance(v, int)}
    return names.get(reason, str(reason))


def main(argv):
    from .options import InputError, check_output_path, options_files, read_options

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
        params = read_options(database.getAll())
        for key in database.getAll():
            if key.startswith("blister_"):
                database.getString(key)  # mark as used for -options_left
        check_output_path(params["output"])
        return _run(PETSc, params, rank)
    except InputError as err:
        _say(rank, f"tsblister: error: {err}")
        return 2


def _run(PETSc, params, rank):
    import petsc4py

    from . import __version__
    from .diagnostics import Diagnostics
    from .grid import Grid
    from .model import Blister
    from .options import help_text
    from .output import Output
    from .stepping import make_ts
    from .trackers import SaveTracker

    comm = PETSc.COMM_WORLD
    wants_help = PETSc.Options().hasName("help")
    if wants_help:
        _say(rank, help_text(), sys.stdout)
    grid = Grid(comm, params["dim"], params["L"], params["bc"],
                default_nodes=201 if params["dim"] == 1 else 81)
    problem = Blister(grid, params)
    ts = make_ts(problem, params)
    if wants_help:
        return 0

    metadata = {
        "tsblister_version": __version__,
        "petsc_version": "%d.%d.%d" % PETSc.Sys.getVersion(),
        "petsc4py_version": petsc4py.__version__,
        "mpi_ranks": comm.getSize(),
        "options": _options_text(PETSc),
    }
    output = Output(params["output"], grid, params, metadata)
    U = problem.initial_state()
    tracker = SaveTracker(grid, Diagnostics(grid, params["eps"]), output, params, rank)
    if not params["quiet"]:
        sizes = "x".join(str(n) for n in grid.sizes)
        _say(rank, f"tsblister {__version__}: {grid.dim}D {sizes} nodes dx={grid.spacing[0]:.4g} "
                   f"bc={params['bc']} mobility={params['mobility']} ts={ts.getType()} "
                   f"ranks={comm.getSize()} output={params['output'] or '-'}", sys.stdout)
    tracker.record(0.0, U)
    ts.setPostStep(tracker)
    try:
        ts.solve(U)
    except KeyboardInterrupt:
        output.close(f"interrupted at t={ts.getTime():.6e}")
        _say(rank, f"tsblister: interrupted at t={ts.getTime():.6e}; output kept")
        return 3
    reason = ts.getConvergedReason()
    if reason < 0 or not tracker.done:
        why = f"stopped at t={ts.getTime():.6e} after {ts.getStepNumber()} steps: " \
              f"{_reason_name(PETSc, reason)}"
        output.close(why)
        _say(rank, f"tsblister: the run could not go on: {why}; output kept")
        return 3
    output.close("finished")
    return 0
