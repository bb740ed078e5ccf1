"""The discrete operator against manufactured solutions, and its conservation."""

import numpy as np
import pytest
from petsc4py import PETSc

from tsblister.grid import Grid, H
from tsblister.model import Blister
from tsblister.options import read_options

A = 0.2


def exact(dim, mesh):
    """h = 1 + A s(x, y) with lap s = -k2 s: then lap^2 h = k2^2 (h - 1) and
    div(h^3 grad p) = k2^2 (3 h^2 |grad h|^2 - k2 h^3 (h - 1))."""
    pi = np.pi
    if dim == 1:
        (x,) = mesh
        s, grad2, k2 = np.sin(pi * x), (A * pi * np.cos(pi * x)) ** 2, pi ** 2
    else:
        x, y = mesh
        s = np.sin(pi * x) * np.cos(pi * y)
        grad2 = (A * pi) ** 2 * ((np.cos(pi * x) * np.cos(pi * y)) ** 2
                                 + (np.sin(pi * x) * np.sin(pi * y)) ** 2)
        k2 = 2 * pi ** 2
    h = 1 + A * s
    return h, k2 ** 2 * (3 * h ** 2 * grad2 - k2 * h ** 3 * (h - 1))


def operator_error(dim, n, mobility, petsc_options):
    petsc_options(da_grid_x=n, da_grid_y=n)
    params = read_options({"blister_dim": str(dim), "blister_bc": "periodic",
                           "blister_mobility": mobility})
    grid = Grid(PETSc.COMM_WORLD, dim, 1.0, "periodic", default_nodes=n)
    model = Blister(grid, params)
    h, rhs = exact(dim, grid.mesh())
    U = grid.da.createGlobalVec()
    u = grid.owned(U, readonly=False)
    u[..., H] = h
    model.make_consistent(U)
    F, Udot = U.duplicate(), U.duplicate()
    Udot.set(0.0)
    model.ifunction(None, 0.0, U, Udot, F)
    err = np.abs(-grid.owned(F)[..., H] - rhs).max()
    return grid.da.comm.tompi4py().allreduce(err, op=__import__("mpi4py").MPI.MAX)


@pytest.mark.parametrize("mobility", ["entropy", "arithmetic"])
@pytest.mark.parametrize("dim", [1, 2])
def test_second_order_convergence(dim, mobility, petsc_options):
    sizes = (20, 40, 80) if dim == 1 else (16, 32, 64)
    errors = [operator_error(dim, n, mobility, petsc_options) for n in sizes]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.9), (errors, orders)


@pytest.mark.parametrize("dim", [1, 2])
def test_pinned_residual_conserves_mass_for_any_state(dim, petsc_options):
    """sum of the h rows of F over all nodes is sum(Udot_h): fluxes telescope, no boundary flux."""
    n = 11
    petsc_options(da_grid_x=n, da_grid_y=n)
    params = read_options({"blister_dim": str(dim)})
    grid = Grid(PETSc.COMM_WORLD, dim, 1.0, "pinned", default_nodes=n)
    model = Blister(grid, params)
    rng = np.random.default_rng(1)
    U = grid.da.createGlobalVec()
    u = grid.owned(U, readonly=False)
    u[...] = rng.uniform(0.1, 1.0, u.shape)
    F, Udot = U.duplicate(), U.duplicate()
    Udot.set(0.0)
    model.ifunction(None, 0.0, U, Udot, F)
    f = grid.owned(F)[..., H]
    scale = np.abs(f).max()
    assert scale > 1.0
    assert abs(f.sum()) < 1e-12 * scale * f.size
