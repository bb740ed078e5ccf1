"""tsblister: the stochastic elastohydrodynamic thin-film equation on PETSc TS."""

import os

# One BLAS thread per process (unless set): the MPI ranks are the parallelism. With
# OpenBLAS's default of a thread per core, 2 ranks on 2 cores oversubscribe and every small
# BLAS call of GMRES spins (multigrid on 2 ranks was 5 times slower; docs/performance.md).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"
