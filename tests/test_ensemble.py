"""Noisy runs from the command line: streams, ensembles, conservation and positivity."""

import h5py
import numpy as np
import pytest

from conftest import ROOT, run_cli

N8 = ROOT / "options/n8.opts"
SMALL = ["-blister_noise_scheme", "implicit", "-blister_dt", 1e-6, "-da_grid_x", 41, "-blister_t_end", 2e-5, "-blister_nsave", 4, "-blister_quiet"]


def run(tmp_path, name, *args, ranks=1):
    out = tmp_path / f"{name}.h5"
    r = run_cli("-options_file", N8, *SMALL, *args, "-blister_output", out, ranks=ranks)
    assert r.returncode == 0, r.stderr
    return h5py.File(out, "r")


def test_same_seed_same_result_other_seed_other_result(tmp_path):
    a = run(tmp_path, "a", "-blister_realizations", 1, "-blister_seed", 1)
    b = run(tmp_path, "b", "-blister_realizations", 1, "-blister_seed", 1)
    c = run(tmp_path, "c", "-blister_realizations", 1, "-blister_seed", 2)
    np.testing.assert_array_equal(a["snapshots/h"][:], b["snapshots/h"][:])
    assert np.abs(a["snapshots/h"][-1] - c["snapshots/h"][-1]).max() > 1e-3


def test_ensemble_rows_equal_single_runs(tmp_path):
    ens = run(tmp_path, "ens", "-blister_realizations", 3)
    assert ens.attrs["realizations_done"] == 3
    e = ens["ensemble"]
    assert e["R"].shape == (3, ens["diagnostics/t"].shape[0])
    np.testing.assert_allclose(ens["diagnostics/R"][:], e["R"][:].mean(axis=0), rtol=1e-14)
    np.testing.assert_allclose(e["R_sem"][:], e["R"][:].std(axis=0, ddof=1) / np.sqrt(3))
    assert e["h_mean"].shape == ens["snapshots/h"].shape
    for k in range(3):
        one = run(tmp_path, f"one{k}", "-blister_realizations", 1, "-blister_realization_first", k)
        np.testing.assert_array_equal(one["diagnostics/R"][:], e["R"][k])
        np.testing.assert_array_equal(one["diagnostics/H"][:], e["H"][k])
        for name in ("limited_faces", "snes_failures", "step_rejections"):
            np.testing.assert_array_equal(one[f"interventions/{name}"][:], e[name][k], name)
    assert np.abs(e["R"][0] - e["R"][1]).max() > 0
    assert e["snes_failures"][0, -1] > 0  # counts that a later member must not inherit


def test_n8_conserves_mass_and_stays_positive_over_thousands_of_steps(tmp_path):
    """N = 8, eps = 0.01: 2000 steps of dt = 1e-6; every intervention is counted."""
    f = run(tmp_path, "long", "-blister_realizations", 1, "-blister_t_end", 2e-3,
            "-blister_nsave", 20, "-blister_snapshot_every", 1)
    mass = f["diagnostics/mass"][:]
    assert np.abs(mass / mass[0] - 1).max() < 1e-10
    assert f["snapshots/h"][:].min() > 0
    limited = f["interventions/limited_faces"][:]
    assert limited[-1] > 0 and np.all(np.diff(limited) >= 0)  # the limiter did act, counted
    print(f"N=8: limited faces {limited[-1]:.0f}, SNES failures retried "
          f"{f['interventions/snes_failures'][-1]:.0f}, mass error "
          f"{np.abs(mass / mass[0] - 1).max():.1e}, min h {f['snapshots/h'][:].min():.2e}")


@pytest.mark.mpi
def test_two_ranks_same_noise(tmp_path):
    """The same seed gives the same noise field on 2 ranks: 100 steps agree to solver tolerance."""
    args = ("-blister_realizations", 1, "-blister_t_end", 1e-4)
    one = run(tmp_path, "one", *args)
    two = run(tmp_path, "two", *args, ranks=2)
    np.testing.assert_allclose(two["snapshots/h"][:], one["snapshots/h"][:], rtol=0, atol=1e-8)
    np.testing.assert_allclose(two["diagnostics/mass"][:], one["diagnostics/mass"][:], rtol=1e-12)


@pytest.mark.mpi
def test_ensemble_groups_equal_the_serial_ensemble(tmp_path):
    serial = run(tmp_path, "serial", "-blister_realizations", 3)
    grouped = run(tmp_path, "grouped", "-blister_realizations", 3, "-blister_ensemble_groups", 2,
                  ranks=2)
    for key in ("ensemble/R", "ensemble/H", "ensemble/mass", "ensemble/h_mean", "diagnostics/R",
                "snapshots/h", "interventions/limited_faces"):
        np.testing.assert_array_equal(grouped[key][:], serial[key][:], err_msg=key)
    assert grouped.attrs["ensemble_groups"] == 2


@pytest.mark.mpi
def test_ensemble_groups_must_divide_the_ranks(tmp_path):
    r = run_cli("-options_file", N8, "-blister_noise_scheme", "implicit", "-blister_dt", 1e-6,
                "-blister_ensemble_groups", 3, "-blister_output",
                tmp_path / "x.h5", ranks=2)
    assert r.returncode == 2 and "-blister_ensemble_groups: 3 does not divide the 2 ranks" in r.stderr
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.mpi
@pytest.mark.parametrize("scheme", ["ts_midpoint", "metropolis"])
def test_two_ranks_same_noise_2d(tmp_path, scheme):
    """ts_midpoint (the 2D default) decomposes the grid, metropolis shares out members:
    either way 2 ranks give 1 rank's films to solver tolerance, on the same noise."""
    args = ("-blister_dim", 2, "-da_grid_x", 21, "-da_grid_y", 21, "-blister_N", 1,
            "-blister_realizations", 1, "-blister_dt", 1e-7, "-blister_noise_dt", 1e-7,
            "-blister_t_end", 1e-5, "-blister_noise_scheme", scheme)
    one = run(tmp_path, "one", *args)
    two = run(tmp_path, "two", *args, ranks=2)
    assert two["snapshots/h"].shape[1:] == (21, 21)
    np.testing.assert_allclose(two["snapshots/h"][:], one["snapshots/h"][:], rtol=0, atol=1e-8)
    mass = two["diagnostics/mass"][:]
    assert np.abs(mass / mass[0] - 1).max() < 1e-10


@pytest.mark.mpi
def test_block_midpoint_2d_members_do_not_depend_on_ranks_or_batch(tmp_path):
    """The midpoint scheme in blocks on a 2D pinned grid: 3 realizations on 2 ranks, and
    realization 1 alone in a batch of one, are bitwise the 1-rank ensemble's rows; every
    step makes its moves (one a block and sweep), mass is exact and h stays positive."""
    args = ("-blister_dim", 2, "-da_grid_x", 13, "-da_grid_y", 13, "-blister_N", 2,
            "-blister_noise_scheme", "midpoint", "-blister_block_size", 4, "-blister_dt", 2e-7,
            "-blister_noise_dt", 4e-7, "-blister_t_end", 4e-6, "-blister_save", "linear")
    one = run(tmp_path, "one", *args, "-blister_realizations", 3)
    two = run(tmp_path, "two", *args, "-blister_realizations", 3, ranks=2)
    alone = run(tmp_path, "alone", *args, "-blister_realizations", 1,
                "-blister_realization_first", 1, "-blister_batch", 1)
    for key in ("ensemble/R", "ensemble/H", "ensemble/mass", "ensemble/moves",
                "ensemble/rejections"):
        np.testing.assert_array_equal(two[key][:], one[key][:], err_msg=key)
    for key in ("R", "H", "moves", "rejections"):
        np.testing.assert_array_equal(alone[f"diagnostics/{key}" if key in ("R", "H") else
                                            f"interventions/{key}"][:],
                                      one[f"ensemble/{key}"][1], err_msg=key)
    steps = round(4e-6 / 2e-7)
    assert (one["ensemble/moves"][:, -1] > 7 * steps).all()
    mass = one["ensemble/mass"][:]
    assert np.abs(mass / mass[:, :1] - 1).max() < 1e-12
    assert one["snapshots/h"][:].min() > 0
