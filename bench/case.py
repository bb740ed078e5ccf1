"""One benchmark case: `python bench/case.py WARM PETSC_OPTIONS...` (also under mpiexec).

Runs one realization of the tsblister run the options describe and prints one JSON line:
wall time per step after the first WARM steps (so the set-up of the coloring or of the
preconditioner is not counted), Newton and Krylov iterations and PETSc's flops (all ranks)
per step, failed Newton solves, peak resident memory (largest rank), the wall time of the
whole solve (without the start-up of Python and PETSc), and the saved times with H there.
"""

import json
import resource
import sys
import time

import petsc4py

import tsblister  # noqa: F401  (before PETSc loads BLAS: one BLAS thread per rank)


def main(argv):
    warm = int(argv[1])
    petsc4py.init([argv[0]] + argv[2:])
    from mpi4py import MPI
    from petsc4py import PETSc

    from tsblister.options import read_petsc_options
    from tsblister.run import integrate
    from tsblister.steppers.ts import TSStepper

    sim = TSStepper(PETSc.COMM_WORLD, read_petsc_options(PETSc.Options()))
    ts = sim.ts
    mark = {}

    def monitor(ts, step, t, U):
        if step == warm:
            mark.update(wall=time.perf_counter(), snes=ts.getSNESIterations(),
                        ksp=ts.getKSPIterations(), fail=ts.getSNESFailures(),
                        flops=PETSc.Log.getFlops())

    ts.setMonitor(monitor)
    start = time.perf_counter()
    tracker = integrate(sim, 0)
    end = time.perf_counter()
    steps = ts.getStepNumber() - warm
    comm = MPI.COMM_WORLD
    flops = comm.allreduce(PETSc.Log.getFlops() - mark["flops"])
    rss = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, op=MPI.MAX)
    if comm.rank == 0:
        print(json.dumps({
            "steps": steps,
            "ms_per_step": 1e3 * (end - mark["wall"]) / steps,
            "newton_per_step": (ts.getSNESIterations() - mark["snes"]) / steps,
            "krylov_per_step": (ts.getKSPIterations() - mark["ksp"]) / steps,
            "flops_per_step": flops / steps,
            "failed_solves": ts.getSNESFailures() - mark["fail"],
            "peak_mb": rss / 1024.0,
            "solve_s": end - start,
            "t_saved": [float(v) for v in tracker.rows["t"]],
            "H_saved": [float(v) for v in tracker.rows["H"]],
        }), flush=True)


if __name__ == "__main__":
    main(sys.argv)
