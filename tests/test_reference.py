"""The exact midpoint scheme against an independent integration of the same discrete SDE:
plain Euler-Maruyama written from the equations (bench/em_reference.py), below the explicit
limit of the stiffest mode, on the same Brownian path (docs/noise.md, "Why ts_midpoint does
not converge to the exact scheme")."""

import sys

import h5py
import numpy as np
import pytest

from conftest import ROOT, run_cli

sys.path.insert(0, str(ROOT / "bench"))
from em_reference import diagnose, member_on_path  # noqa: E402

MEMBERS, T_END, LEVEL = 8, 1e-5, 12  # EM at dt = 1e-6/2^12 = 2.4e-10 (a_max dt < 1)


def euler_maruyama(orientation):
    x = np.linspace(-1.0, 1.0, 41)
    h0 = 0.01 + 1.0 - np.tanh(50.0 * x * x)
    marks = np.array([round(T_END / (1e-6 / 2 ** LEVEL))])
    out = np.zeros((MEMBERS, 1, x.size))
    for r in range(MEMBERS):
        h = h0.copy()
        member_on_path(h, x[1] - x[0], 32.0, 1e-6, LEVEL, round(T_END / 1e-6), marks, 2018, r,
                       out[r], orientation)
    return diagnose(out[:, 0])


def assert_on_the_path(got, em, mirror, keys, label):
    """A scheme's values against EM on its path, realization by realization: the mean of
    the relative differences within 3 SE of zero, their rms under a quarter of that against
    EM on the mirror path (the same law, another path)."""
    for key in keys:
        rel = got[key] / em[key] - 1.0
        apart = got[key] / mirror[key] - 1.0
        assert abs(rel.mean()) < 3.0 * rel.std(ddof=1) / np.sqrt(rel.size), (key, rel)
        assert np.sqrt(np.mean(rel ** 2)) < 0.25 * np.sqrt(np.mean(apart ** 2)), (key, apart)
        print(f"{label} {key}: mean {rel.mean():+.2e} rms {np.sqrt(np.mean(rel ** 2)):.2e}, "
              f"mirror rms {np.sqrt(np.mean(apart ** 2)):.2e}")


def test_the_exact_midpoint_scheme_follows_euler_maruyama_on_its_path(tmp_path):
    """Realization by realization at t = 1e-5 (40 steps of options/n8.opts): the paired
    differences of R, the front and H are within 3 SE of zero, and their rms is under a
    quarter of that against EM on the mirror path, whose law is the same (measured: 1% to
    3%, against 10% to 15%), so only a path that is truly shared passes."""
    out = tmp_path / "exact.h5"
    proc = run_cli("-options_file", "options/n8.opts", "-blister_realizations", MEMBERS,
                   "-blister_t_end", T_END, "-blister_nsave", 2, "-blister_quiet",
                   "-blister_output", out)
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out) as f:
        exact = {k: f["ensemble"][k][:, -1] for k in ("R", "front", "H")}
        assert abs(f["diagnostics/t"][-1] - T_END) < 1e-12
    assert_on_the_path(exact, euler_maruyama(1.0), euler_maruyama(-1.0), ("R", "front", "H"),
                       "exact")


NODES_2D, MEMBERS_2D, T_2D = 17, 8, 1e-4


def test_the_2d_reference_draws_the_schemes_brownian_path():
    """bench/em_reference.py's own bridge, walked leaf by leaf, gives noise.face_normals'
    normals on every face of a 2D grid (x faces the cosine, y faces the sine of their lower
    node's counter), at every sub-interval of two noise intervals: to the last bit where
    numpy's log, cos and sin are libm's, as the compiled reference's are, and to rounding
    where numpy takes its own AVX-512 ones (X86_V4: some normals 1 or 2 ulp apart on an AMD
    EPYC; equal there with NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL")."""
    from em_reference import BrownianPath, faces_2d, path_leaf
    from tsblister.lattice import Lattice
    from tsblister.noise import face_normals
    lo, hi, comp = faces_2d(NODES_2D, NODES_2D)
    lat = Lattice((NODES_2D, NODES_2D), (0.125, 0.125), False)
    assert set(zip(lo, hi, comp)) == set(zip(lat.lo, lat.hi, lat.component))
    level, z = 4, np.zeros(lo.size)
    path = BrownianPath(lo, comp, level)
    for interval in (0, 5):
        path.cur[:], path.parent[:], bridge = -1, -1, {}
        for pos in range(1 << level):
            path_leaf(3, 7, interval, level, pos, *path.arrays(), z)
            ref = face_normals(3, np.array([7]), interval, level, pos, lo, comp, bridge)[0]
            np.testing.assert_allclose(z, ref, rtol=0, atol=1e-14)  # O(1) normals


def euler_maruyama_2d(orientation):
    from em_reference import BrownianPath, faces_2d, member_2d
    x = np.linspace(-1.0, 1.0, NODES_2D)
    X, Y = np.meshgrid(x, x)
    h0 = (0.01 + 1.0 - np.tanh(50.0 * (X * X + Y * Y))).ravel()
    lo, hi, comp = faces_2d(NODES_2D, NODES_2D)
    out = np.zeros((MEMBERS_2D, 1, h0.size))
    for r in range(MEMBERS_2D):
        h, path = h0.copy(), BrownianPath(lo, comp, 20)
        member_2d(h, NODES_2D, x[1] - x[0], 0.5, 1.6e-6, 0.4, 20, np.array([T_2D]), 0, r,
                  lo, hi, *path.arrays(), out[r], orientation)
    return diagnose(out[:, 0].reshape(MEMBERS_2D, NODES_2D, NODES_2D))


SCHEMES_2D = {"ts_midpoint": ["-blister_noise_scheme", "ts_midpoint", "-ts_type", "theta",
                               "-ts_theta_theta", 0.5, "-ts_adapt_type", "none"],
              "blocks": ["-blister_noise_scheme", "midpoint", "-blister_block_size", 4,
                         "-options_left", 0]}


@pytest.mark.parametrize("scheme", list(SCHEMES_2D))
def test_2d_schemes_follow_euler_maruyama_on_their_path(tmp_path, scheme):
    """ts_midpoint and the midpoint scheme in blocks (17^2, N = 1, dt = 2e-7 on the path of
    1.6e-6) against EM on the same path (a_max dt <= 0.4) at t = 1e-4: as the 1D test above
    (measured, ts_midpoint: R within 0.01%, H within 0.1%, rms 0.03% and 0.3% against 4%
    and 7% on the mirror path)."""
    out = tmp_path / "ts.h5"
    proc = run_cli("-options_file", "options/n0_2d.opts", "-da_grid_x", NODES_2D,
                   "-da_grid_y", NODES_2D, "-blister_N", 1, "-blister_realizations", MEMBERS_2D,
                   "-blister_t_end", T_2D, "-blister_dt", 2e-7, "-blister_noise_dt", 1.6e-6,
                   *SCHEMES_2D[scheme], "-blister_nsave", 2, "-blister_quiet",
                   "-blister_output", out)
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out) as f:
        ts = {k: f["ensemble"][k][:, -1] for k in ("R", "front", "H")}
        assert abs(f["diagnostics/t"][-1] - T_2D) < 1e-12
    # the front moves by whole nodes: the same on 8 of 8 paths here
    assert_on_the_path(ts, euler_maruyama_2d(1.0), euler_maruyama_2d(-1.0), ("R", "H"), scheme)
