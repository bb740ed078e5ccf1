"""-blister_noise_scheme ts_midpoint: the implicit midpoint noisy step through PETSc TS.

The Jacobian with the stage noise against finite differences; the Brownian path is the
batched midpoint scheme's, face for face, and a realization the exact midpoint scheme never
rejects is ts_midpoint's to solver tolerance; a refined step is a node of the Brownian tree;
a failing step is refined and counted, and a run that cannot be refined within
-blister_noise_depth stops in one line. The Gibbs test of the scheme is in test_gibbs.py.
"""

import h5py
import numpy as np
import pytest

from conftest import run_cli
from test_jacobian import SHIFT, analytic, build, compare, fd_jacobian, state
from tsblister.lattice import Lattice
from tsblister.noise import MidpointNoise, dyadic_step, face_normals
from tsblister.options import read_options


class StepOf:
    """What MidpointNoise.stage reads of a TS: the step being solved."""

    def __init__(self, t, dt):
        self.t, self.dt = t, dt

    def getTime(self):
        return self.t

    def getTimeStep(self):
        return self.dt


def midpoint_model(petsc_options, dim, bc, dt=1e-6, **extra):
    model = build(petsc_options, dim, bc, "entropy", N=8, noise_scheme="ts_midpoint",
                  dt=dt, **extra)
    noise = MidpointNoise(model, model.params)
    noise.stage(StepOf(3 * dt, dt))
    model.noise_source = noise.source
    model.midpoint = False  # the end-point domain check reads the TS; it has no derivative
    return model, noise


@pytest.mark.parametrize("bc", ["pinned", "periodic"])
@pytest.mark.parametrize("dim", [1, 2])
def test_jacobian_matches_with_the_stage_noise(petsc_options, dim, bc):
    model, noise = midpoint_model(petsc_options, dim, bc)
    U = state(model, "noisy")
    assert model.ito_scale == 0.5
    assert compare(model, U) <= 1.0
    noise.rate *= 1.01  # the Jacobian's noise term 1% off: caught
    A = analytic(model, U, SHIFT)
    noise.rate /= 1.01
    B, roundoff = fd_jacobian(model, U, SHIFT)
    assert (np.abs(A - B) / (1e-6 * np.abs(A) + 100 * roundoff + 1e-300)).max() > 2.0


def test_the_path_is_the_batched_midpoints(petsc_options):
    """1D pinned: the face normals of every sub-interval are those the batched midpoint
    scheme draws (the same faces, lower nodes and stream), so both run one Brownian path."""
    dt = 2.5e-7
    model, noise = midpoint_model(petsc_options, 1, "pinned", dt=dt, noise_dt=1e-6,
                                  realization_first=0)
    lat = Lattice(model.grid.sizes, model.grid.spacing, periodic=False)
    for t, step, level, position in ((0.0, dt, 2, 0), (5e-6 + 7.5e-7, dt, 2, 3),
                                     (3e-6 + 1.25e-7, dt / 2, 3, 1)):
        noise.realization = 4
        noise.stage(StepOf(t, step))
        assert noise.key == (4, int(np.floor(t / 1e-6 + 1e-9)), level, position)
        batch = face_normals(0, np.array([4]), noise.key[1], level, position, lat.lo,
                             lat.component)[0]
        # faces between free nodes; the sign: xi drives D(sqrt(m) xi), the batch's move
        # the mass from lower to upper node
        np.testing.assert_array_equal(noise.xi[0][2:-2], -batch)
        assert not noise.xi[0][[0, 1, -2, -1]].any()  # outside, and the closed faces


def test_an_accepted_step_is_the_exact_schemes_move(tmp_path):
    """The exact midpoint scheme proposes the implicit-midpoint move that ts_midpoint takes
    (the noise and mobility at the stage, half the Ito drift): on one Brownian path, a
    realization whose every proposal the exact scheme accepted is ts_midpoint's to solver
    tolerance, by two independent solvers (compiled Newton on the face moves, SNES on the
    three fields)."""
    common = ("-options_file", "options/n8.opts", "-blister_realizations", 6,
              "-blister_t_end", 5e-6, "-blister_nsave", 3, "-blister_quiet")
    runs = {}
    for scheme in ("midpoint", "ts_midpoint"):
        out = tmp_path / f"{scheme}.h5"
        proc = run_cli(*common, "-blister_noise_scheme", scheme, "-blister_output", out)
        assert proc.returncode == 0, proc.stderr
        with h5py.File(out, "r") as f:
            runs[scheme] = {k: f["ensemble"][k][:, -1] for k in ("rejections", "H",
                                                                   "R_domain", "mass")}
    exact, ts = runs["midpoint"], runs["ts_midpoint"]
    kept = exact["rejections"] == 0
    assert kept.sum() >= 2, exact["rejections"]
    for key in ("H", "R_domain", "mass"):
        np.testing.assert_allclose(ts[key][kept], exact[key][kept], rtol=1e-6, err_msg=key)
    assert np.abs(ts["H"] - exact["H"]).max() > 0  # the ensembles are not one run twice


def test_dyadic_step():
    dt = 1e-6
    assert dyadic_step(3 * dt, dt) == pytest.approx(dt)
    assert dyadic_step(3 * dt + dt / 2, dt) == pytest.approx(dt / 2)
    assert dyadic_step(3 * dt + dt / 4, dt) == pytest.approx(dt / 4)
    assert dyadic_step(3 * dt + 3 * dt / 8, dt) == pytest.approx(dt / 8)
    t = 0.0
    for step in [dt / 4] + [None] * 3:  # after a refined first quarter: dt/4, dt/2, dt
        t += step if step is not None else dyadic_step(t, dt)
    assert t == pytest.approx(2 * dt)


ROUGH = ["-blister_dim", 2, "-da_grid_x", 17, "-da_grid_y", 17, "-blister_N", 8,
         "-blister_noise_scheme", "ts_midpoint",
         "-blister_t_end", 4e-5, "-blister_nsave", 4, "-blister_save", "linear", "-blister_quiet"]


def test_a_failing_step_is_refined_on_the_bridge(tmp_path):
    """At a dt whose noise drives nodes of the film to h <= 0, the steps are refined (and
    counted as retried Newton solves); mass is conserved and h stays positive."""
    out = tmp_path / "rough.h5"
    proc = run_cli(*ROUGH, "-blister_dt", 2e-6, "-blister_output", out)
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out) as f:
        assert f["parameters"].attrs["noise_scheme"] == "ts_midpoint"
        refined = f["interventions/snes_failures"][-1]
        mass = f["diagnostics/mass"][:]
        assert refined > 0
        assert f["snapshots/h"][:].min() > 0
    np.testing.assert_allclose(mass, mass[0], rtol=1e-10)


def test_no_refinement_left_stops_in_one_line(tmp_path):
    proc = run_cli(*ROUGH, "-blister_dt", 2e-6, "-blister_noise_depth", 0,
                   "-blister_output", tmp_path / "x.h5")
    assert proc.returncode == 4
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "-blister_noise_depth 0" in lines[0], proc.stderr


@pytest.mark.parametrize("other", [("-ts_theta_endpoint", "true"), ("-ts_type", "bdf")])
def test_the_scheme_is_tstheta_midpoint(tmp_path, other):
    proc = run_cli(*ROUGH, "-blister_dt", 1e-8, *other)
    assert proc.returncode == 2
    assert "ts_midpoint" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_options_default():
    """ts_midpoint runs when asked: the 2D default is the exact midpoint scheme in blocks."""
    params = read_options({"blister_dim": "2", "blister_N": "1"})
    assert (params["noise_scheme"], params["block_size"]) == ("midpoint", 4)
    assert read_options({"blister_dim": "2", "blister_noise_scheme": "ts_midpoint"})[
        "noise_scheme"] == "ts_midpoint"
    assert read_options({"blister_N": "1"})["noise_scheme"] == "midpoint"
