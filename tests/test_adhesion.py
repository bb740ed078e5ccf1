"""Adhesion pressures (springs, van der Waals) against the linear theory of the discrete equations."""

import numpy as np
import pytest
from petsc4py import PETSc

from tsblister.grid import H
from tsblister.options import read_options
from tsblister.steppers.ts import TSStepper
from tsblister.theory import discrete_laplacian_symbol


def periodic_film(petsc_options, n, h0, amplitude, dt, steps, shape=None, **params):
    """A periodic film h0 + amplitude shape(x) (default cos(pi x)) after `steps`
    Crank-Nicolson steps; returns the simulation, h and the cos(pi x) amplitude."""
    petsc_options(da_grid_x=n, ts_type="theta", ts_theta_theta=0.5, ts_adapt_type="none")
    values = {"dim": 1, "bc": "periodic", "ic": "flat", "h0": h0, "dt": dt,
              "t_end": steps * dt, "nsave": 1, "save": "linear", "quiet": 1,
              "newton_htol": 1e-14, **params}
    sim = TSStepper(PETSc.COMM_WORLD, read_options({f"blister_{k}": str(v)
                                                     for k, v in values.items()}))
    x = sim.grid.coordinates[0]
    U = sim.problem.initial_state()
    shape = shape or (lambda x: np.cos(np.pi * x))
    sim.grid.owned(U, readonly=False)[..., H] += amplitude * shape(x)
    sim.problem.make_consistent(U)
    ts = sim.ts
    ts.setTime(0.0)
    ts.setStepNumber(0)
    ts.setTimeStep(dt)
    ts.setMaxTime(steps * dt)
    ts.setPostStep(None)
    ts.solve(U)
    assert ts.getStepNumber() == steps
    h = sim.grid.owned(U)[..., H]
    mode = 2 * np.mean((h - h.mean()) * np.cos(np.pi * x))
    return sim, h, mode


def cn_factor(a, dt, steps):
    return ((1 - a * dt / 2) / (1 + a * dt / 2)) ** steps


def test_flat_film_at_rest_length_stays(petsc_options):
    _, h, _ = periodic_film(petsc_options, 30, 0.5, 0.0, 1e-4, 20, spring=100, spring_length=0.5)
    np.testing.assert_allclose(h, 0.5, rtol=0, atol=1e-14)


@pytest.mark.parametrize("S", [0.0, 50.0, 400.0])
def test_spring_perturbation_decays_at_the_linear_rate(petsc_options, S):
    l, n, dt, steps, amp = 0.5, 30, 2e-4, 40, 1e-5
    sim, h, mode = periodic_film(petsc_options, n, l, amp, dt, steps, spring=S, spring_length=l)
    lam = discrete_laplacian_symbol((np.pi,), sim.grid.spacing)
    a = l ** 3 * lam * (lam ** 2 + S)
    assert mode / amp == pytest.approx(cn_factor(a, dt, steps), rel=1e-4)
    assert abs(np.sum(h) / n - l) < 1e-14  # mass


def test_van_der_waals_film_grows_at_the_linear_rate(petsc_options):
    """Attraction destabilises the long waves: a = h0^3 lambda (lambda^2 - Gamma/h0^4) < 0."""
    h0, n, dt, steps, amp = 1.0, 30, 2e-4, 40, 1e-6
    lam = 4 / (2 / n) ** 2 * np.sin(np.pi * (2 / n) / 2) ** 2
    gamma = 2 * lam ** 2
    sim, _, mode = periodic_film(petsc_options, n, h0, amp, dt, steps, vdw=gamma)
    a = h0 ** 3 * lam * (lam ** 2 - gamma / h0 ** 4)
    assert a < 0
    assert mode / amp == pytest.approx(cn_factor(a, dt, steps), rel=1e-4)
    assert mode > amp


def test_small_blister_on_springs_relaxes_as_the_linear_theory_says(petsc_options):
    """Near equilibrium (a blister of height 1e-5 on a film at the springs' rest length),
    every Fourier mode of h decays at its own rate a = l^3 lambda (lambda^2 + S)."""
    l, n, dt, steps, amp, S = 0.2, 40, 1e-4, 30, 1e-5, 250.0
    bump = lambda x: 1 - np.tanh(50 * x ** 2)
    sim, h, _ = periodic_film(petsc_options, n, l, amp, dt, steps, shape=bump, spring=S,
                              spring_length=l)
    x = sim.grid.coordinates[0]
    k = 2 * np.pi * np.fft.fftfreq(n, sim.grid.spacing[0])
    lam = discrete_laplacian_symbol((k,), sim.grid.spacing)
    expected = np.fft.fft(amp * bump(x)) * cn_factor(l ** 3 * lam * (lam ** 2 + S), dt, steps)
    got = np.fft.fft(h - l)
    big = np.abs(expected) > 1e-3 * np.abs(expected).max()
    assert big.sum() > 10
    np.testing.assert_allclose(got[big], expected[big], rtol=1e-3)


def test_blister_with_springs_conserves_mass(tmp_path):
    import h5py

    from conftest import ROOT, run_cli
    out = tmp_path / "s.h5"
    r = run_cli("-options_file", ROOT / "options/spring.opts", "-da_grid_x", 101,
                "-blister_t_end", 1e-3, "-blister_quiet", "-blister_output", out)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        m = f["diagnostics/mass"][:]
    assert np.abs(m / m[0] - 1).max() < 1e-10
