"""The analytic Jacobian (tsblister/jacobian.py) against finite differences of the residual.

In process (one rank): every entry of the assembled J = dF/dU + shift dF/dUdot against a
dense central-difference Jacobian of `Blister.ifunction`, on small grids (nx != ny in 2D, so
that swapped axes show), for both mobilities, pinned and periodic, a smooth and a rough
state, springs, van der Waals, the Ito drift and the faded implicit noise source. Deliberately wrong
derivatives (1% off) must be caught. Measured on these cases: the worst entry uses at most
4e-3 of its tolerance; a 1% error exceeds it 5e3 to 1e4 times. Through the command line: PETSc's -snes_test_jacobian
on 1 and 2 ranks, and the same H(t) with -blister_jacobian fd and analytic.
"""

import re

import h5py
import numba
import numpy as np
import pytest
from petsc4py import PETSc

import tsblister.jacobian as jacobian
from conftest import ROOT, run_cli
from tsblister.grid import Grid, H
from tsblister.jacobian import AnalyticJacobian
from tsblister.model import Blister
from tsblister.noise import FaceNoise
from tsblister.options import read_options
from tsblister.steppers.ts import block_matrices

EPS = np.finfo(float).eps
STEP = 1e-6  # relative FD step
RTOL = 1e-6  # truncation: O(STEP^2) relative, times a few powers of h^-1; far below this
ROUND = 100.0  # roundoff allowance, in units of eps S_i / d_j (see `compare`)
SHIFT = 3.7e5


def build(petsc_options, dim, bc, mobility, **extra):
    nx, ny = (15, 1) if dim == 1 else (8, 6)
    petsc_options(da_grid_x=nx, da_grid_y=ny)
    values = {"dim": dim, "bc": bc, "mobility": mobility, "noise_scheme": "implicit", **extra}
    params = read_options({f"blister_{k}": str(v) for k, v in values.items()})
    grid = Grid(PETSc.COMM_WORLD, dim, 1.0, bc, default_nodes=nx)
    block_matrices(grid)  # the matrix type make_ts gives: BAIJ in 2D
    return Blister(grid, params)


def state(model, kind, seed=3):
    """A smooth blister, or the blister times 1 + 0.3 uniform(-1, 1); psi, p consistent."""
    U = model.initial_state()
    if kind == "noisy":
        h = model.grid.owned(U, readonly=False)[..., H]
        h *= 1.0 + 0.3 * np.random.default_rng(seed).uniform(-1, 1, h.shape)
        model.make_consistent(U)
    return U


def with_noise(model, U0, seed=5):
    """Freeze the implicit noise at U0 and return a state that drains some donors below
    the fade threshold floor * h0 (r well inside (0, 1)) and leaves the others above it."""
    noise = FaceNoise(model, N=8.0, seed=11, floor=0.1)
    noise.freeze(U0, 1, 1e-6)
    model.noise_source = noise.source
    U = U0.copy()
    h = model.grid.owned(U, readonly=False)[..., H]
    rng = np.random.default_rng(seed)
    drained = rng.random(h.shape) < 0.4
    h *= np.where(drained, rng.uniform(0.02, 0.08, h.shape), rng.uniform(0.5, 1.5, h.shape))
    model.make_consistent(U)
    return U


def residual(model, U, Udot, F):
    model.ifunction(None, 0.0, U, Udot, F)
    return F.getArray().copy()


def fd_jacobian(model, U, shift):
    """Dense central differences of F in U (step STEP |u_j|, at least STEP times 1e-3 of
    the field's maximum), plus shift times the (linear, exact) differences in Udot.

    Returns the Jacobian and the roundoff allowance eps S_i / d_j per entry, where
    S_i = sum_k |J_ik u_k| + |F_i| bounds the terms that F_i sums (the residual is linear
    in psi and p, and |J_ik u_k| is within a factor 3 of each nonlinear term as well)."""
    u0 = U.getArray().copy()
    n = u0.size
    Udot, F = U.duplicate(), U.duplicate()
    Udot.set(0.0)
    f0 = residual(model, U, Udot, F)
    floor = 1e-3 * np.abs(u0.reshape(-1, 3)).max(axis=0)
    J = np.zeros((n, n))
    steps = np.zeros(n)
    for j in range(n):
        d = STEP * max(abs(u0[j]), floor[j % 3])
        e = np.zeros(n)
        e[j] = d
        U.setArray(u0 + e)
        fp = residual(model, U, Udot, F)
        U.setArray(u0 - e)
        fm = residual(model, U, Udot, F)
        J[:, j] = (fp - fm) / (2 * d)
        steps[j] = d
    U.setArray(u0)
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1.0
        Udot.setArray(e)
        J[:, j] += shift * (residual(model, U, Udot, F) - f0)
    scale = np.abs(J) @ np.abs(u0) + np.abs(f0)
    return J, EPS * scale[:, None] / steps[None, :]


def analytic(model, U, shift):
    jac = AnalyticJacobian(model)
    jac.assemble(U, shift, jac.matrix)
    return jac.matrix.convert("dense").getDenseArray().copy()


def compare(model, U, shift=SHIFT):
    """Worst |J - Jfd| / (RTOL |J| + ROUND eps S_i / d_j) over all entries (pass: <= 1)."""
    A = analytic(model, U, shift)
    B, roundoff = fd_jacobian(model, U, shift)
    assert np.abs(A).max() > 0
    return float((np.abs(A - B) / (RTOL * np.abs(A) + ROUND * roundoff + 1e-300)).max())


@pytest.mark.parametrize("kind", ["smooth", "noisy"])
@pytest.mark.parametrize("bc", ["pinned", "periodic"])
@pytest.mark.parametrize("mobility", ["entropy", "arithmetic"])
@pytest.mark.parametrize("dim", [1, 2])
def test_matches_finite_differences(petsc_options, dim, mobility, bc, kind):
    model = build(petsc_options, dim, bc, mobility)
    assert compare(model, state(model, kind)) <= 1.0


@pytest.mark.parametrize("adhesion", [{"spring": 250, "spring_length": 0.3}, {"vdw": 2.0},
                                      {"vdw": 1e-3, "spring": 25, "spring_length": 0.01}])
@pytest.mark.parametrize("dim", [1, 2])
def test_matches_with_adhesion(petsc_options, dim, adhesion):
    model = build(petsc_options, dim, "pinned", "entropy", **adhesion)
    assert compare(model, state(model, "noisy")) <= 1.0


@pytest.mark.parametrize("bc", ["pinned", "periodic"])
@pytest.mark.parametrize("dim", [1, 2])
def test_matches_with_implicit_noise_source(petsc_options, dim, bc):
    model = build(petsc_options, dim, bc, "entropy", N=8)
    U = with_noise(model, state(model, "noisy"))
    assert compare(model, U) <= 1.0


def _scaled(function, factor):
    return lambda *a: factor * function(*a)


@pytest.mark.parametrize("dim", [1, 2])
@pytest.mark.parametrize("wrong", ["mobility entropy", "mobility arithmetic", "adhesion",
                                   "fade", "ito entropy", "ito arithmetic", "pinned p row"])
def test_wrong_derivative_is_caught(petsc_options, monkeypatch, dim, wrong):
    """Each derivative, 1% off, fails the comparison: the tolerance is not too loose."""
    mobility = wrong.split()[-1] if wrong.startswith(("mobility", "ito")) else "entropy"
    model = build(petsc_options, dim, "pinned", mobility, vdw=2.0, N=8)
    U = with_noise(model, state(model, "noisy"))
    assert compare(model, U) <= 1.0
    if wrong.startswith(("mobility", "ito")):
        # The face terms are compiled (jacobian._face_kernel): a helper with one derivative
        # 1% off, and a fresh kernel that compiles against it.
        name = "mobility_point" if wrong.startswith("mobility") else "skew_point"
        right = getattr(jacobian, name)

        @numba.njit
        def off(a, b, entropy):
            values = right(a, b, entropy)
            return (values[0], 1.01 * values[1]) + values[2:]
        monkeypatch.setattr(jacobian, name, off)
        monkeypatch.setattr(jacobian, "_face_kernel", numba.njit(jacobian._face_kernel.py_func))
    elif wrong == "adhesion":
        monkeypatch.setattr(jacobian, "adhesion_derivative",
                            _scaled(jacobian.adhesion_derivative, 1.01))
    elif wrong == "fade":
        monkeypatch.setattr(jacobian, "fade_derivative", _scaled(jacobian.fade_derivative, 1.01))
    else:  # p = p(inward neighbour) on the boundary, with the neighbour 1% off
        original = AnalyticJacobian._blocks

        def blocks(self, gu, shift):
            for rf, rn, ok, cf, cn, v in original(self, gu, shift):
                yield rf, rn, ok, cf, cn, (-1.01 if cn is self.neighbour else v)
        monkeypatch.setattr(AnalyticJacobian, "_blocks", blocks)
    assert compare(model, U) > 2.0


@pytest.mark.parametrize("bc", ["pinned", "periodic"])
def test_block_matrix_has_the_aij_entries(petsc_options, bc):
    """2D assembles 3 x 3 node blocks (BAIJ, by default) through block CSR; the same
    entries as the COO assembly of AIJ, to round-off."""
    model = build(petsc_options, 2, bc, "entropy", vdw=2.0, N=8)
    U = with_noise(model, state(model, "noisy"))
    assert AnalyticJacobian(model).matrix.getType() == "seqbaij"
    blocked = analytic(model, U, SHIFT)
    model.grid.da.setMatType("aij")
    plain = analytic(model, U, SHIFT)
    assert np.abs(blocked - plain).max() <= 1e-14 * np.abs(plain).max()


def test_padded_ghosts_are_numpy_edge_padding(petsc_options):
    model = build(petsc_options, 2, "pinned", "entropy")
    U = state(model, "noisy")
    local = model.grid.da.createLocalVec()
    model.grid.da.globalToLocal(U, local)
    expected = np.pad(local.getArray().reshape(model.grid.local_shape), model.grid.pad, "edge")
    assert np.array_equal(model.grid.ghosted(U, local), expected)


# ----- through the command line -----
RATIO = re.compile(r"\|\|J - Jfd\|\|_F/\|\|J\|\|_F = ([0-9.eE+-]+)")
TEST = ["-blister_jacobian", "analytic", "-blister_pc_rebuild_its", 0, "-blister_jacobian_reuse", 0,
        "-blister_quiet", "-snes_test_jacobian",
        "-mat_fd_type", "ds"]


@pytest.mark.parametrize("ranks, args", [
    (1, ["-options_file", "options/n8.opts", "-blister_noise_scheme", "implicit", "-blister_dt", 1e-6,
         "-da_grid_x", 21, "-blister_realizations", 1, "-blister_t_end", 3e-6]),
    pytest.param(2, ["-options_file", "options/n8.opts", "-blister_noise_scheme", "implicit",
                     "-blister_dt", 1e-6, "-da_grid_x", 21, "-blister_realizations", 1,
                     "-blister_t_end", 2e-6, "-blister_bc", "periodic", "-blister_mobility",
                     "arithmetic"], marks=pytest.mark.mpi),
    pytest.param(2, ["-options_file", "options/n0_2d.opts", "-da_grid_x", 9, "-da_grid_y", 7,
                     "-blister_t_end", 3e-9, "-blister_spring", 50], marks=pytest.mark.mpi),
])
def test_petsc_jacobian_check(ranks, args):
    """PETSc's own check on 1 and 2 ranks: dense forward differences with a relative step
    per entry (-mat_fd_type ds; the default step follows |U|, dominated by p, and is too
    coarse for h: 4e-3 with van der Waals). Measured: 1e-9 to 4e-8, 1.4e-5 on the first
    noisy iterate (forward-difference error: central differences give 1e-10 there). With
    dm/da 1% off the 1D noisy case reads 7e-4 to 4e-3, but the smooth 2D blister hardly
    changes (those entries are small in ||J||_F): the entrywise tests are the sharp check."""
    r = run_cli(*args, *TEST, ranks=ranks, timeout=120)
    assert r.returncode == 0, r.stderr
    ratios = [float(x) for x in RATIO.findall(r.stdout + r.stderr)]
    assert len(ratios) >= 3
    assert max(ratios) < 1e-4, ratios


def _run(tmp_path, name, jac, ranks=1):
    out = tmp_path / f"{name}.h5"
    r = run_cli("-options_file", ROOT / "options/n8.opts", "-blister_noise_scheme", "implicit", "-blister_dt", 1e-6,
                "-da_grid_x", 41,
                "-blister_realizations", 1, "-blister_t_end", 5e-6, "-blister_save", "linear",
                "-blister_nsave", 5, "-blister_quiet", "-blister_jacobian", jac,
                "-blister_newton_htol", 1e-10,
                "-blister_output", out, ranks=ranks, timeout=120)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        return f["diagnostics/H"][:], f["snapshots/h"][:]


@pytest.mark.mpi
def test_same_run_as_fd(tmp_path):
    """1D noisy, 5 steps: H(t) and h agree to the Newton tolerance (max |dh| <= 1e-10 max h)."""
    H_fd, h_fd = _run(tmp_path, "fd", "fd")
    H_an, h_an = _run(tmp_path, "an", "analytic")
    H_an2, h_an2 = _run(tmp_path, "an2", "analytic", ranks=2)
    assert len(H_fd) == 6
    for H_, h_ in ((H_an, h_an), (H_an2, h_an2)):
        np.testing.assert_allclose(H_, H_fd, rtol=1e-9, atol=0)
        assert np.abs(h_ - h_fd).max() < 1e-9 * np.abs(h_fd).max()


@pytest.mark.parametrize("bc", ["pinned", "periodic"])
@pytest.mark.parametrize("dim", [1, 2])
def test_multigrids_pattern_is_the_same_matrix_without_the_explicit_zeros(petsc_options,
                                                                         dim, bc):
    """-blister_jacobian_pattern exact stores the Jacobian's own entries only: the same AIJ
    matrix as the full stencil's (to round-off), in at most 60% of the entries."""
    mats = []
    for pattern in ("full", "exact"):
        model = build(petsc_options, dim, bc, "entropy", jacobian_pattern=pattern)
        model.grid.da.setMatType(PETSc.Mat.Type.AIJ)
        U = with_noise(model, state(model, "noisy"))  # the noise source, before the Jacobian
        jac = AnalyticJacobian(model)
        jac.assemble(U, SHIFT, jac.matrix)
        mats.append(jac.matrix)
    stored = [m.getInfo()["nz_used"] for m in mats]
    full, exact = (m.convert("dense").getDenseArray() for m in mats)
    row_scale = np.abs(full).max(axis=1, keepdims=True)  # COO sums repeats in another order
    assert np.all(np.abs(full - exact) <= 1e-14 * row_scale)
    assert np.count_nonzero(exact) <= stored[1] < 0.6 * stored[0]
