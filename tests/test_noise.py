"""Noise: the random stream, conservation, positivity, and the linear theory of the spectrum."""

import numpy as np
import pytest
from petsc4py import PETSc

from tsblister.noise import philox4x32, standard_normals
from tsblister.options import read_options
from tsblister.run import integrate
from tsblister.steppers.ts import TSStepper
from tsblister.theory import (discrete_laplacian_symbol, independent_modes,
                              measured_structure_function, structure_function)


def test_philox_known_answers():
    """Random123's known-answer vectors for Philox4x32-10."""
    cases = [((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
             ((0xFFFFFFFF,) * 4, (0xFFFFFFFF,) * 2, (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
             ((0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344), (0xA4093822, 0x299F31D0),
              (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1))]
    for counter, key, expected in cases:
        out = philox4x32([np.array([c], dtype=np.uint64) for c in counter], key)
        assert tuple(int(o[0]) for o in out) == expected


def test_normals_are_standard_and_independent():
    z0, z1 = standard_normals(seed=7, realization=3, step=11, index=np.arange(200000))
    for z in (z0, z1):
        assert abs(z.mean()) < 0.01 and abs(z.std() - 1) < 0.01
    assert abs(np.corrcoef(z0, z1)[0, 1]) < 0.01
    assert abs(np.corrcoef(z0[:-1], z0[1:])[0, 1]) < 0.01
    other, _ = standard_normals(seed=7, realization=4, step=11, index=np.arange(200000))
    assert abs(np.corrcoef(z0, other)[0, 1]) < 0.01
    again, _ = standard_normals(seed=7, realization=3, step=11, index=np.arange(100, 300))
    np.testing.assert_array_equal(again, z0[100:300])  # a pure function of the index


def simulation(petsc_options, dim, n, **params):
    petsc_options(da_grid_x=n, da_grid_y=n, ts_type="theta",
                  ts_theta_theta=params.pop("theta", 0.5))
    values = {"blister_dim": dim, "blister_quiet": 1, **{f"blister_{k}": v for k, v in params.items()}}
    return TSStepper(PETSc.COMM_WORLD, read_options({k: str(v) for k, v in values.items()}))


SPECTRUM_CASES = [
    # dim, nodes, scheme, theta, realizations
    (1, 30, "implicit", 0.5, 150),
    (1, 30, "explicit", 1.0, 150),
    (2, 15, "implicit", 0.5, 60),
]


@pytest.mark.parametrize("dim, n, scheme, theta, M", SPECTRUM_CASES)
def test_structure_function_matches_linear_theory(petsc_options, dim, n, scheme, theta, M):
    """S(k, t) of a flat periodic film with noise against the discrete linear theory,
    within 3 standard errors at every resolved k (k != 0)."""
    N, h0, dt, steps = 0.01, 1.0, 4e-5, 50
    sim = simulation(petsc_options, dim, n, theta=theta, bc="periodic", ic="flat", h0=h0, N=N,
                     noise_scheme=scheme, dt=dt, t_end=steps * dt, nsave=1, save="linear",
                     seed=2026)
    fields = [integrate(sim, r).snapshots["h"][-1] for r in range(M)]
    spacing = sim.grid.spacing
    S = measured_structure_function(fields, spacing)  # [M, (ny,) nx]
    k = np.meshgrid(*[2 * np.pi * np.fft.fftfreq(nk, d) for nk, d in zip(sim.grid.sizes, spacing)],
                    indexing="xy")
    lam = discrete_laplacian_symbol(k, spacing)
    expected = structure_function(lam, h0, N, dt, steps, theta, scheme)
    # Groups of modes: each distinct lambda in 1D; 10 log-spaced bins of lambda in 2D.
    # In a group every independent sample S/expected has mean 1 under the theory.
    moving = (lam > 0) & independent_modes(lam.shape)  # |DFT|^2 at -k repeats k
    if dim == 1:
        groups = np.unique(np.round(lam[moving], 6), return_inverse=True)[1]
    else:
        edges = np.geomspace(lam[moving].min(), lam[moving].max() * (1 + 1e-12), 11)
        groups = np.digitize(lam[moving], edges) - 1
    ratios = S[:, moving] / expected[moving]
    worst = 0.0
    for g in np.unique(groups):
        r = ratios[:, groups == g].ravel()
        z = (r.mean() - 1) / (r.std(ddof=1) / np.sqrt(r.size))
        worst = max(worst, abs(z))
        assert abs(z) <= 3, (g, r.mean(), z)
    if scheme == "explicit":
        # The test discriminates: the implicit scheme's theory is far off at the top group.
        other = structure_function(lam, h0, N, dt, steps, theta, "implicit")[moving]
        r = (S[:, moving] / other)[:, groups == groups.max()].ravel()
        assert r.mean() > 100
    print(f"{dim}D {scheme} theta={theta}: worst deviation {worst:.2f} standard errors")


def _h(sim, U):
    return sim.grid.owned(U)[..., 0].copy()


def _one_step(sim, U, t0, step0, dt):
    """One deterministic step of sim's TS from state U at (t0, step0)."""
    ts = sim.ts
    ts.setPreStep(None)
    ts.setPostStep(None)
    ts.setTime(t0)
    ts.setStepNumber(step0)
    ts.setTimeStep(dt)
    ts.setMaxTime(t0 + dt)
    ts.solve(U)
    assert ts.getStepNumber() == step0 + 1


@pytest.mark.parametrize("theta", [1.0, 0.5])
def test_integrator_keeps_the_post_step_increment(petsc_options, theta):
    """One and two noisy steps equal deterministic steps (with the Ito drift) plus
    increments computed by hand."""
    dt = 1e-8
    common = dict(theta=theta, N=8, noise_scheme="explicit", dt=dt, nsave=2, save="linear",
                  seed=5, newton_htol=1e-13)
    petsc_options(ts_adapt_type="none", ts_theta_endpoint=1)  # the noisy run's defaults
    noisy = simulation(petsc_options, 1, 41, t_end=2 * dt, **common)
    tracker = integrate(noisy, 0)
    h_run = [np.asarray(h) for h in tracker.snapshots["h"][1:]]
    assert noisy.ts.getStepNumber() == 2 and tracker.rows["snes_failures"][-1] == 0
    hand = simulation(petsc_options, 1, 41, t_end=2 * dt, **common)  # hooks off in _one_step
    U = hand.problem.initial_state()
    for step in (0, 1):
        _one_step(hand, U, step * dt, step, dt)
        dh = noisy.noise.increment(U, step + 1, dt)
        u = hand.grid.owned(U, readonly=False)
        u[..., 0] += dh
        hand.problem.make_consistent(U)
        assert np.abs(dh).max() > 1e-4  # a real kick, not a no-op
        np.testing.assert_allclose(_h(hand, U), h_run[step], rtol=0, atol=1e-10, err_msg=f"step {step}")


def test_bdf_restart_after_a_jump_is_a_half_step_pair():
    """u' = -u, dt = 0.1, TSBDF order 2, post-step adds 1: PETSc restarts the history and
    takes a backward-Euler half step and a BDF2 half step, 0.90630 per step: neither BDF2
    on the stored history nor backward Euler (0.90909). Hence noise refuses TSBDF."""
    u = PETSc.Vec().createSeq(1)
    u.set(1.0)
    ts = PETSc.TS().create(comm=PETSc.COMM_SELF)
    ts.setType(PETSc.TS.Type.BDF)
    ts.setIFunction(lambda ts, t, x, xdot, f: (xdot + x).copy(f), u.duplicate())
    ts.setIJacobian(lambda ts, t, x, xdot, shift, J, P: (P.zeroEntries(), P.shift(shift + 1.0),
                                                         P.assemble()),
                    PETSc.Mat().createDense((1, 1), comm=PETSc.COMM_SELF).setUp())
    ts.setTimeStep(0.1)
    ts.setMaxSteps(2)
    ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
    ts.setMaxTime(1.0)
    opts = PETSc.Options()
    opts["bdftoy_ts_bdf_order"] = 2
    opts["bdftoy_ts_adapt_type"] = "none"
    ts.setOptionsPrefix("bdftoy_")
    ts.setFromOptions()
    values = []

    def jump(ts):
        x = ts.getSolution()
        values.append(x.getArray(readonly=True)[0])
        x.shift(1.0)

    ts.setPostStep(jump)
    ts.solve(u)
    half_pair = (2 / 1.05 - 0.5) / 1.55
    assert values[0] == pytest.approx(half_pair, rel=1e-10)
    assert values[1] / (values[0] + 1.0) == pytest.approx(half_pair, rel=1e-10)
    assert abs(half_pair - 1 / 1.1) > 1e-3


def test_noise_refuses_bdf_and_adaptive_steps(tmp_path):
    from conftest import ROOT, run_cli
    out = tmp_path / "x.h5"
    for extra, needle in ((["-ts_type", "bdf"], "-ts_type bdf: noise"),
                          (["-ts_adapt_type", "basic"], "-ts_adapt_type basic: noise")):
        args = ["-options_file", ROOT / "options/n8.opts", "-blister_noise_scheme",
                "implicit", "-blister_dt", 1e-6] + extra
        if extra[0] == "-ts_adapt_type":
            args = ["-blister_N", 8, "-blister_noise_scheme", "implicit", "-blister_dt", 1e-6] + extra
        r = run_cli(*args, "-blister_output", out)
        assert r.returncode == 2 and needle in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
        assert not out.exists()


@pytest.mark.parametrize("mobility", ["entropy", "arithmetic"])
@pytest.mark.parametrize("dim, bc", [(1, "pinned"), (1, "periodic"), (2, "pinned"), (2, "periodic")])
def test_ito_drift_is_the_divergence_of_the_mobility_matrix(petsc_options, dim, bc, mobility):
    """ito_drift = (N^2/2) sum_j dA_ij/dh_j, with A(h) read off the deterministic flux
    (div(m grad p) = -dV A(h) p, the operator whose noise has covariance N^2 dt A) and
    differentiated numerically: independent of the closed-form dm/da - dm/db."""
    from tsblister.grid import H, P
    from tsblister.model import flux_divergence, ito_drift

    N = 3.0
    sim = simulation(petsc_options, dim, 9 if dim == 1 else 6, bc=bc, mobility=mobility, N=N)
    grid, model = sim.grid, sim.problem
    U = model.initial_state()
    u = grid.owned(U, readonly=False)
    rng = np.random.default_rng(1)
    u[..., H] = rng.uniform(0.2, 1.5, u[..., H].shape)
    h = u[..., H].copy()
    shape, size = h.shape, h.size

    def A(hv):
        cols = []
        for j in range(size):
            w = grid.owned(U, readonly=False)
            w[..., H] = hv.reshape(shape)
            w[..., P] = np.eye(size)[j].reshape(shape)
            g = grid.ghosted(U, model.local)
            cols.append(-flux_divergence(g[..., H], g[..., P], grid.spacing, model.face_mobility,
                                         grid.closed_faces).ravel() / grid.dV)
        return np.array(cols).T

    d = 1e-6
    expected = np.zeros(size)
    for j in range(size):
        e = np.zeros(size)
        e[j] = d
        expected += (A(h.ravel() + e)[:, j] - A(h.ravel() - e)[:, j]) / (2 * d)
    expected *= N ** 2 / 2
    w = grid.owned(U, readonly=False)
    w[..., H] = h
    g = grid.ghosted(U, model.local)
    got = ito_drift(g[..., H], grid.spacing, N, model.skew, grid.closed_faces).ravel()
    assert np.abs(expected).max() > 1.0
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-7 * np.abs(expected).max())
