"""Figures 2 to 5 of the paper and the exponent table from a campaign's HDF5 files:
`python -m tsblister.plot` (__main__). read: the files; tables: the fits and the
crossover; figures: the four figures (matplotlib)."""
