"""Deterministic runs (N = 0) against theory: mass, spreading exponents, steppers agree."""

import h5py
import numpy as np
import pytest

from conftest import ROOT, run_cli
from tsblister.theory import EXPONENTS, ensemble_exponent, fit_power_law

N0 = ROOT / "options/n0.opts"
N0_2D = ROOT / "options/n0_2d.opts"


def run(tmp_path, name, *args, ranks=1):
    out = tmp_path / f"{name}.h5"
    r = run_cli(*args, "-blister_quiet", "-blister_output", out, ranks=ranks)
    assert r.returncode == 0, r.stderr
    f = h5py.File(out, "r")
    assert f.attrs["status"] == "finished"
    return f


@pytest.mark.parametrize("mobility", ["entropy", "arithmetic"])
@pytest.mark.parametrize("dim", [1, 2])
def test_mass_conserved(tmp_path, dim, mobility):
    if dim == 1:
        args = ["-options_file", N0, "-da_grid_x", 101, "-blister_t_end", 1e-2]
    else:
        args = ["-options_file", N0_2D, "-da_grid_x", 25, "-da_grid_y", 25, "-blister_t_end", 1e-4]
    with run(tmp_path, "mass", *args, "-blister_mobility", mobility, "-blister_nsave", 20) as f:
        mass = f["diagnostics/mass"][:]
        assert f["diagnostics/t"].shape[0] == 21
        h = f["snapshots/h"][:]
    assert np.abs(mass / mass[0] - 1).max() < 1e-10
    assert h[-1].max() < 0.9 * h[0].max()  # it did spread


def test_spreading_1d(tmp_path):
    """R ~ t^(2/17) and H ~ t^(-2/17) over t in [1e-3, 1e-1] within 10%, 201 nodes."""
    with run(tmp_path, "n0", "-options_file", N0) as f:
        t, R, H = (f["diagnostics"][k][:] for k in ("t", "R", "H"))
    b_R, _ = fit_power_law(t, R, 1e-3, 1e-1)
    b_H, _ = fit_power_law(t, H, 1e-3, 1e-1)
    e_R, e_H = EXPONENTS[(1, "deterministic")]
    assert abs(b_R / e_R - 1) < 0.1, b_R
    assert abs(b_H / e_H - 1) < 0.1, b_H


def test_spreading_2d_height(tmp_path):
    """H ~ t^(-2/11) within 10% over the decade [1e-4, 1e-3] on a coarse 41 x 41 grid."""
    with run(tmp_path, "n0_2d", "-options_file", N0_2D, "-da_grid_x", 41, "-da_grid_y", 41,
             "-blister_t_end", 1e-3) as f:
        t, H, X = (f["diagnostics"][k][:] for k in ("t", "H", "X"))
    b_H, _ = fit_power_law(t, H, 1e-4, 1e-3)
    assert abs(b_H / EXPONENTS[(2, "deterministic")][1] - 1) < 0.1, b_H
    assert np.abs(X).max() < 1e-10  # the symmetric blister stays centred


def test_theta_and_bdf_agree(tmp_path):
    """Crank-Nicolson and BDF2, both adaptive at rtol 1e-4, agree to that tolerance."""
    runs = []
    for name, stepper in (("bdf", ["-ts_type", "bdf", "-ts_bdf_order", 2]),
                          ("cn", ["-ts_type", "theta", "-ts_theta_theta", 0.5])):
        with run(tmp_path, name, "-options_file", N0, *stepper) as f:
            runs.append({k: f["diagnostics"][k][:] for k in ("t", "H", "R")})
    bdf, cn = runs
    np.testing.assert_array_equal(bdf["t"], cn["t"])
    for key in ("H", "R"):
        assert np.abs(cn[key] / bdf[key] - 1).max() < 1e-3


@pytest.mark.mpi
@pytest.mark.parametrize("dim", [1, 2])
def test_two_ranks_equal_one(tmp_path, dim):
    """The domain decomposition changes nothing beyond the solver tolerances, here tight
    (the 2D default is LU on 1 rank and additive Schwarz on 2)."""
    if dim == 1:
        args = ["-options_file", N0, "-blister_t_end", 1e-3]
    else:
        args = ["-options_file", N0_2D, "-da_grid_x", 25, "-da_grid_y", 25, "-blister_t_end", 1e-4,
                "-blister_newton_kappa", 0, "-ksp_rtol", 1e-10]
    one = run(tmp_path, "one", *args)
    two = run(tmp_path, "two", *args, ranks=2)
    assert two.attrs["mpi_ranks"] == 2
    for key in ("t", "mass", "H", "R"):
        np.testing.assert_allclose(two["diagnostics"][key][:], one["diagnostics"][key][:],
                                   rtol=1e-8, atol=0)
    np.testing.assert_allclose(two["snapshots/h"][:], one["snapshots/h"][:], rtol=0, atol=1e-8)


def test_ensemble_exponent_error_is_the_spread_over_ensembles():
    """The jackknife SE of an ensemble's exponent matches the scatter of the exponent over
    400 independent ensembles of 40 noisy power laws (within 15%); the least-squares SE of
    the mean curve's fit, about 10 times too small here, does not."""
    rng = np.random.default_rng(5)
    t = np.geomspace(1e-4, 1e-3, 21)

    def ensemble():
        b = 0.25 + 0.05 * rng.standard_normal((40, 1))
        return t ** b * np.exp(0.02 * rng.standard_normal((40, t.size)))

    fits = np.array([ensemble_exponent(t, ensemble()) for _ in range(400)])
    spread = fits[:, 0].std(ddof=1)
    assert abs(fits[:, 1].mean() / spread - 1) < 0.15
    assert fit_power_law(t, ensemble().mean(axis=0))[1] < 0.3 * spread
