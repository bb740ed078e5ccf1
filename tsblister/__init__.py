"""tsblister: the stochastic elastohydrodynamic thin-film equation on PETSc TS."""

__version__ = "0.1.0"
