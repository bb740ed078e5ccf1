"""The steppers: how the members of a run advance.

ts: one member in PETSc TS (the deterministic runs and the TS noise schemes: explicit,
implicit, ts_midpoint); metropolis: the batched frozen-mobility Metropolis step on any grid;
midpoint: the batched implicit-midpoint Metropolis step (1D pinned), compiled. The batched
steppers act on (members, free nodes) arrays on a lattice.Lattice.
"""
