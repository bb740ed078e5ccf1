"""The Gibbs test: the noisy film samples the exact equilibrium of the discrete equations.

A flat periodic film leaves exp(-E/kT) invariant (E = dV sum (lap h)^2/2, kT = N^2/2),
restricted to h > 0. E is quadratic, so that measure is a Gaussian of S(k) = N^2/(2 lam^2),
conditioned on min h > 0; theory.gibbs_samples draws it exactly, independently of any
integrator. The Metropolis scheme is run at the production stiffness a dt >= 1e3
(a = h0^3 lam_max^3) at three amplitudes: rms roughness about 10% of h0, about 30%, and one
where positivity binds; its stationary S(k) (mode by mode in 1D, in lambda bins in 2D)
and the 1%, 10% and 50% quantiles of h must agree with the exact ones within 3 standard
errors (independent realizations for the simulation, independent samples for the
reference).
"""

import numpy as np
import pytest
from petsc4py import PETSc

from tsblister.lattice import Lattice
from tsblister.steppers.blocks import BlockMidpoint
from tsblister.steppers.metropolis import Metropolis
from tsblister.steppers.midpoint import Midpoint
from tsblister.options import read_options
from tsblister.run import integrate
from tsblister.steppers.ts import TSStepper
from tsblister.theory import (gibbs_comparison, gibbs_samples, gibbs_structure_function,
                              pinned_gibbs_comparison, pinned_gibbs_modes, pinned_gibbs_samples)

PARAMS = dict(ito_correction=True, mobility="entropy", vdw=0.0, spring=0.0,
              spring_length=0.01, seed=2026)


def gaussian_rms(shape, spacing, N):
    """rms roughness of the unconstrained Gibbs Gaussian: sqrt(sum S(k) / |domain|)."""
    S = gibbs_structure_function(shape, spacing, N)
    return float(np.sqrt(S.sum() / (np.prod(spacing) * np.prod(shape))))


def simulate(shape, spacing, N, dt, realizations, steps, burn, every):
    """Films of `realizations` independent chains, each started from its own exact sample
    (so no burn-in bias can hide or fake an error), every `every` steps after `burn`."""
    lattice = Lattice(tuple(reversed(shape)), spacing, periodic=True)
    scheme = Metropolis(lattice, dict(PARAMS, N=N), np.zeros(0), dt)
    start, _ = gibbs_samples(shape, spacing, N, 1.0, realizations, np.random.default_rng(99))
    h = start.reshape(realizations, lattice.n)
    lin = scheme.linearization(h)
    members = np.arange(realizations)
    films, accepted = [], 0
    for n in range(steps):
        h, lin, tally = scheme.step(h, lin, *scheme.inputs(members, n, 0, 0))
        accepted += (tally[0] - tally[1]).sum()
        if n >= burn and (n - burn) % every == 0:
            films.append(h.reshape((realizations,) + shape))
    mass = h.sum(axis=1) / lattice.n
    return np.swapaxes(np.array(films), 0, 1), accepted / (steps * realizations), mass


CASES = [
    # dim, nodes per side, N, dt, realizations, steps, sample every, positivity binds
    pytest.param(1, 32, 1.34, 1e-5, 48, 600, 5, False, id="1D-rms10%"),
    pytest.param(1, 32, 4.0, 1e-5, 48, 600, 5, False, id="1D-rms30%"),
    pytest.param(1, 32, 8.0, 1e-5, 48, 600, 5, True, id="1D-positivity-binds"),
    pytest.param(2, 8, 1.05, 1e-3, 48, 250, 2, False, id="2D-rms10%"),
    pytest.param(2, 8, 3.14, 1e-3, 48, 250, 2, False, id="2D-rms30%"),
    pytest.param(2, 8, 4.0, 1e-3, 48, 250, 2, True, id="2D-positivity-binds"),
]


@pytest.mark.parametrize("dim, n, N, dt, realizations, steps, every, binds", CASES)
def test_metropolis_samples_the_exact_gibbs_measure(dim, n, N, dt, realizations, steps, every,
                                                     binds):
    shape, spacing = (n,) * dim, (2.0 / n,) * dim
    lam_max = dim * 4.0 / spacing[0] ** 2
    assert lam_max ** 3 * dt >= 1e3  # at least the production stiffness (options/n8.opts at dt = 1e-6: 1e2 to 4e3)
    rms = gaussian_rms(shape, spacing, N)
    if binds:  # the Gaussian's 0.1% quantile of h is below 0.1 h0
        assert 1.0 - 3.09 * rms < 0.1
    films, accepted, mass = simulate(shape, spacing, N, dt, realizations, steps, 0, every)
    reference, kept = gibbs_samples(shape, spacing, N, 1.0, 20000, np.random.default_rng(7))
    out = gibbs_comparison(films, reference, spacing)
    print(f"\n{dim}D n={n} N={N} a_max dt={lam_max ** 3 * dt:.2g} rms {rms:.3f} "
          f"(Gaussian kept by positivity {kept:.3f}) accepted {accepted:.3f}")
    print("S/exact  " + " ".join(f"{v:.2f}" for v in out["S_ratio"]))
    print("S z      " + " ".join(f"{v:+.1f}" for v in out["S_z"]))
    print("P(h < q) " + " ".join(f"q={q:.3f}: {a:.4f}/{b:.4f} ({z:+.1f})" for q, a, b, z in
                                 zip(out["quantile"], out["fraction_below"],
                                     out["fraction_below_reference"], out["fraction_below_z"])))
    np.testing.assert_allclose(mass, 1.0, atol=1e-12)
    assert accepted > 0.3  # the chains move: agreement is not the exact start kept
    assert np.all(films > 0)
    assert np.abs(out["S_z"]).max() < 3
    assert np.abs(out["fraction_below_z"]).max() < 3
    if binds:
        assert kept < 0.95  # the constraint changes the exact measure


PINNED = [
    # nodes, rms roughness target, dt, chains, steps, sample every, positivity binds
    pytest.param(17, 0.1, 1e-4, 96, 300, 5, False, id="1D-pinned-rms10%"),
    pytest.param(17, 0.3, 1e-4, 96, 300, 5, False, id="1D-pinned-rms30%"),
    pytest.param(17, 0.4, 1e-4, 96, 300, 5, True, id="1D-pinned-positivity-binds"),
]


@pytest.mark.parametrize("nodes, rms, dt, chains, steps, every, binds", PINNED)
def test_midpoint_samples_the_exact_pinned_gibbs_measure(nodes, rms, dt, chains, steps, every,
                                                          binds):
    """The midpoint scheme (1D pinned only) on a film pinned to h = 1 at both ends, from
    exact samples, against the exact Gaussian on the plane of fixed mass (conditioned on
    h > 0): mode variances and quantile fractions within 3 standard errors."""
    dx = 2.0 / (nodes - 1)
    assert (4.0 / dx ** 2) ** 3 * dt >= 1e3
    modes, var = pinned_gibbs_modes(nodes, dx, 1.0)
    N = rms / np.sqrt(var.sum() / (nodes - 2))  # rms roughness sqrt(trace(cov)/nodes)
    if binds:
        assert 1.0 - 3.09 * rms < 0.1
    lattice = Lattice((nodes,), (dx,), periodic=False)
    scheme = Midpoint(lattice, dict(PARAMS, N=N), np.ones(2), dt)
    h, _ = pinned_gibbs_samples(nodes, dx, N, chains, np.random.default_rng(99))
    lin = scheme.linearization(h)
    members, films, accepted = np.arange(chains), [], 0
    for n in range(steps):
        h, lin, tally = scheme.step(h, lin, *scheme.inputs(members, n, 0, 0))
        accepted += (tally[0] - tally[1]).sum()
        if n % every == every - 1:
            films.append(h.copy())
    films = np.swapaxes(np.array(films), 0, 1)
    reference, kept = pinned_gibbs_samples(nodes, dx, N, 20000, np.random.default_rng(7))
    out = pinned_gibbs_comparison(films, reference, modes)
    print(f"\npinned n={nodes} N={N:.2f} rms {rms} (kept by positivity {kept:.3f}) accepted "
          f"{accepted / (steps * chains):.3f}")
    print("S z      " + " ".join(f"{v:+.1f}" for v in out["S_z"]))
    print("P(h < q) z " + " ".join(f"{z:+.1f}" for z in out["fraction_below_z"]))
    np.testing.assert_allclose(h.sum(axis=1), reference[0].sum(), rtol=0, atol=1e-12)
    assert accepted / (steps * chains) > 0.3
    assert np.all(films > 0)
    assert np.abs(out["S_z"]).max() < 3
    assert np.abs(out["fraction_below_z"]).max() < 3
    if binds:
        assert kept < 0.95


def exact_start(dim, bc, n, amplitude, chains):
    """(N, spacing, start films [chains, free nodes], exact reference samples, the fraction
    of Gaussian draws kept by positivity, pinned modes or None) of a Gibbs case. Periodic:
    N = amplitude; pinned: N makes the rms roughness amplitude."""
    shape = (n,) * dim
    rng, ref_rng = np.random.default_rng(99), np.random.default_rng(7)
    if bc == "periodic":
        spacing = (2.0 / n,) * dim
        start, _ = gibbs_samples(shape, spacing, amplitude, 1.0, chains, rng)
        reference, kept = gibbs_samples(shape, spacing, amplitude, 1.0, 20000, ref_rng)
        return amplitude, spacing, start.reshape(chains, -1), reference, kept, None
    spacing = (2.0 / (n - 1),) * dim
    _, var = pinned_gibbs_modes(n, spacing[0], 1.0, dim)
    N = amplitude / np.sqrt(var.sum() / (n - 2) ** dim)
    modes, _ = pinned_gibbs_modes(n, spacing[0], N, dim)
    start, _ = pinned_gibbs_samples(n, spacing[0], N, chains, rng, dim)
    reference, kept = pinned_gibbs_samples(n, spacing[0], N, 20000, ref_rng, dim)
    return N, spacing, start, reference, kept, modes


# dim, bc, nodes per side, N (periodic) or rms target (pinned), dt, chains, steps, sample
# every, positivity binds, nodes a block along each axis. The stiffness of the other tests
# (a_max dt >= 1e3).
BLOCKS = [
    pytest.param(1, "periodic", 32, 1.34, 1e-5, 48, 400, 5, False, 8, id="1D-periodic-rms10%"),
    pytest.param(1, "periodic", 32, 4.0, 1e-5, 48, 400, 5, False, 8, id="1D-periodic-rms30%"),
    pytest.param(1, "periodic", 32, 8.0, 1e-5, 48, 400, 5, True, 8, id="1D-periodic-binds"),
    pytest.param(1, "pinned", 17, 0.1, 1e-4, 96, 300, 5, False, 4, id="1D-pinned-rms10%"),
    pytest.param(1, "pinned", 17, 0.3, 1e-4, 96, 300, 5, False, 4, id="1D-pinned-rms30%"),
    pytest.param(1, "pinned", 17, 0.4, 1e-4, 96, 300, 5, True, 4, id="1D-pinned-binds"),
    pytest.param(2, "periodic", 8, 1.05, 5e-4, 48, 150, 3, False, 3, id="2D-periodic-rms10%"),
    pytest.param(2, "periodic", 8, 3.14, 5e-4, 48, 150, 3, False, 3, id="2D-periodic-rms30%"),
    pytest.param(2, "periodic", 8, 4.0, 5e-4, 48, 150, 3, True, 3, id="2D-periodic-binds"),
    pytest.param(2, "pinned", 9, 0.1, 5e-4, 48, 150, 3, False, 3, id="2D-pinned-rms10%"),
    pytest.param(2, "pinned", 9, 0.3, 5e-4, 48, 150, 3, False, 3, id="2D-pinned-rms30%"),
    pytest.param(2, "pinned", 9, 0.4, 5e-4, 48, 150, 3, True, 3, id="2D-pinned-binds"),
]


@pytest.mark.parametrize("dim, bc, n, amplitude, dt, chains, steps, every, binds, size",
                         BLOCKS)
def test_block_midpoint_samples_the_exact_gibbs_measure(dim, bc, n, amplitude, dt, chains,
                                                         steps, every, binds, size):
    """The midpoint scheme in blocks (-blister_block_size) from exact samples: each block's
    move is exact for the Gibbs measure given the rest of the film, so the step is exact:
    S(k) (periodic: by lambda bins in 2D; pinned: by mode in 1D, in bins in 2D) and the
    quantile fractions within 3 standard errors; mass exact; acceptance above 0.8."""
    N, spacing, start, reference, kept, modes = exact_start(dim, bc, n, amplitude, chains)
    lattice = Lattice((n,) * dim, spacing, periodic=bc == "periodic")
    scheme = BlockMidpoint(lattice, dict(PARAMS, N=N, block_size=size),
                           np.ones((~lattice.free).sum()), dt)
    h, lin = start.copy(), scheme.linearization(start)
    members, films, tallies = np.arange(chains), [], 0
    for step in range(steps):
        h, lin, tally = scheme.step(h, lin, *scheme.inputs(members, step, 0, 0))
        tallies = tallies + tally.sum(axis=1)
        if step % every == every - 1:
            films.append(h.copy())
    films = np.swapaxes(np.array(films), 0, 1)
    if modes is None:
        out = gibbs_comparison(films.reshape(films.shape[:2] + (n,) * dim), reference, spacing)
    else:
        out = pinned_gibbs_comparison(films, reference, modes, bins=6 if dim == 2 else None)
    accepted = 1 - tallies[1] / tallies[0]
    print(f"\nblocks {dim}D {bc} n={n} N={N:.3g} size {size} a_max dt="
          f"{(dim * 4.0 / spacing[0] ** 2) ** 3 * dt:.2g} (kept by positivity {kept:.3f}) "
          f"accepted {accepted:.3f} of {tallies[0] / (steps * chains):.1f} moves a step")
    print("S z      " + " ".join(f"{v:+.1f}" for v in out["S_z"]))
    print("P(h < q) z " + " ".join(f"{z:+.1f}" for z in out["fraction_below_z"]))
    np.testing.assert_allclose(h.sum(axis=1), start.sum(axis=1), rtol=0, atol=1e-11)
    assert accepted > 0.8 and tallies[0] > 3 * steps * chains
    assert np.all(films > 0)
    assert np.abs(out["S_z"]).max() < 3
    assert np.abs(out["fraction_below_z"]).max() < 3
    if binds:
        assert kept < 0.95


def simulate_ts(scheme, shape, N, dt, start, steps, every, bc="periodic"):
    """Films [realizations, times, ...] of a TS noise scheme through TSStepper, one
    realization (its own stream) after another, each started from its film of `start`
    ([realizations, ...], the whole grid), every `every` steps."""
    opts = PETSc.Options()
    grid_keys = {"da_grid_x": shape[-1]} if len(shape) == 1 else \
        {"da_grid_x": shape[-1], "da_grid_y": shape[0]}
    for key, value in grid_keys.items():
        opts[key] = value
    values = {"dim": len(shape), "bc": bc, "ic": "flat", "N": N, "dt": dt,
              "noise_scheme": scheme, "t_end": steps * dt, "save": "linear",
              "nsave": steps // every, "quiet": 1, "seed": PARAMS["seed"]}
    try:
        sim = TSStepper(PETSc.COMM_SELF, read_options({f"blister_{k}": str(v)
                                                         for k, v in values.items()}))
        films, refined = [], 0
        for k, film in enumerate(start):
            sim.problem.initial_height = lambda film=film: film.copy()
            tracker = integrate(sim, k)
            films.append(np.array(tracker.snapshots["h"][1:]))
            refined += tracker.rows["snes_failures"][-1]
    finally:
        for key in grid_keys:
            opts.delValue(key)
    return np.array(films), refined


def ts_midpoint_gibbs(dim, bc, n, amplitude, dt, chains, steps, every):
    """The Gibbs comparison of ts_midpoint from exact samples: (out of gibbs_comparison or
    pinned_gibbs_comparison, films, start films, a_max dt, fraction kept by positivity,
    refined steps). Periodic: N = amplitude; pinned: N makes the rms roughness amplitude."""
    shape = (n,) * dim
    rng, ref_rng = np.random.default_rng(99), np.random.default_rng(7)
    if bc == "periodic":
        spacing = (2.0 / n,) * dim
        N = amplitude
        start, _ = gibbs_samples(shape, spacing, N, 1.0, chains, rng)
        reference, kept = gibbs_samples(shape, spacing, N, 1.0, 20000, ref_rng)
    else:
        spacing = (2.0 / (n - 1),) * dim
        _, var = pinned_gibbs_modes(n, spacing[0], 1.0, dim)
        N = amplitude / np.sqrt(var.sum() / (n - 2) ** dim)
        modes, var = pinned_gibbs_modes(n, spacing[0], N, dim)
        interior, _ = pinned_gibbs_samples(n, spacing[0], N, chains, rng, dim)
        start = np.ones((chains,) + shape)
        start[(slice(None),) + (slice(1, -1),) * dim] = interior.reshape((chains,) + (n - 2,) * dim)
        reference, kept = pinned_gibbs_samples(n, spacing[0], N, 20000, ref_rng, dim)
    stiffness = (dim * 4.0 / spacing[0] ** 2) ** 3 * dt
    films, refined = simulate_ts("ts_midpoint", shape, N, dt, start, steps, every, bc)
    if bc == "periodic":
        out = gibbs_comparison(films, reference, spacing)
    else:
        inner = films[(slice(None), slice(None)) + (slice(1, -1),) * dim]
        out = pinned_gibbs_comparison(inner.reshape(inner.shape[:2] + (-1,)), reference, modes,
                                      bins=6 if dim == 2 else None)
    out["N"] = N
    return out, films, start, stiffness, kept, refined


# dim, bc, nodes per side, N (periodic) or rms target (pinned), dt, chains, steps, every,
# positivity binds. dt is where bench/gibbs.py --ts-midpoint starts its scan (a_max dt >=
# 1e3, as the exact schemes' tests); at that stiffness the scheme is biased on the pinned
# and 2D films and wherever positivity binds (docs/noise.md).
TS_MIDPOINT = [
    pytest.param(1, "periodic", 32, 1.34, 1e-6, 24, 400, 10, False, id="1D-periodic-rms10%"),
    pytest.param(1, "periodic", 32, 4.0, 1e-6, 24, 400, 10, False, id="1D-periodic-rms30%"),
    pytest.param(1, "periodic", 32, 8.0, 1e-6, 24, 400, 10, True, id="1D-periodic-binds"),
    pytest.param(1, "pinned", 17, 0.1, 1e-4, 24, 200, 5, False, id="1D-pinned-rms10%"),
    pytest.param(1, "pinned", 17, 0.4, 1e-4, 24, 200, 5, True, id="1D-pinned-binds"),
    pytest.param(2, "periodic", 8, 1.05, 5e-4, 24, 200, 4, False, id="2D-periodic-rms10%"),
    pytest.param(2, "periodic", 8, 4.0, 5e-4, 24, 200, 4, True, id="2D-periodic-binds"),
    pytest.param(2, "pinned", 9, 0.3, 5e-4, 24, 200, 4, False, id="2D-pinned-rms30%"),
]
# The cases CI runs, at the largest dt of the scan that passed (the rest: bench/gibbs.py).
CI = {"1D-periodic-rms10%": 1e-6, "1D-pinned-rms10%": 6.25e-6, "2D-periodic-rms10%": 1.25e-4}


@pytest.mark.parametrize("dim, bc, n, amplitude, dt, chains, steps, every, binds",
                         [pytest.param(*c.values[:4], CI[c.id], *c.values[5:], id=c.id)
                          for c in TS_MIDPOINT if c.id in CI])
def test_ts_midpoint_samples_the_exact_gibbs_measure(dim, bc, n, amplitude, dt, chains, steps,
                                                      every, binds):
    """The unadjusted implicit midpoint in TS (ts_midpoint) from exact samples: S(k)
    (periodic: by mode in 1D, in lambda bins in 2D; pinned: the variance of each mode, in
    bins in 2D) and the quantile fractions of h within 3 standard errors; mass exact."""
    out, films, start, stiffness, kept, refined = ts_midpoint_gibbs(
        dim, bc, n, amplitude, dt, chains, steps, every)
    print(f"\nts_midpoint {dim}D {bc} n={n} N={out['N']:.3g} a_max dt={stiffness:.2g} "
          f"(kept by positivity {kept:.3f}) refined steps {refined:.0f}")
    print("S/exact  " + " ".join(f"{v:.2f}" for v in out["S_ratio"]))
    print("S z      " + " ".join(f"{v:+.1f}" for v in out["S_z"]))
    print("P(h < q) z " + " ".join(f"{z:+.1f}" for z in out["fraction_below_z"]))
    mean = films.reshape(films.shape[:2] + (-1,)).mean(axis=2)
    np.testing.assert_allclose(mean - start.reshape(len(start), -1).mean(axis=1)[:, None], 0,
                               atol=1e-10)
    assert np.all(films > 0)
    assert np.abs(out["S_z"]).max() < 3
    assert np.abs(out["fraction_below_z"]).max() < 3
    if binds:
        assert kept < 0.95
