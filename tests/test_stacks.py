"""The solver stacks of options/stack_*.opts: each runs from -options_file with a model file
and gives the solution of the direct LU default (deterministic runs: a noisy run's retries
depend on the solver, and with them the trajectory). pyamg is tried in 1D only here: in 2D
it is slow beyond small systems (docs/performance.md), so it runs on a small noisy case.
Newton runs to htol (-blister_newton_kappa 0), so that the stacks' solutions differ by their
linear solves alone."""

import h5py
import numpy as np
import pytest

from conftest import run_cli
from tsblister.steppers import ts as stepping

TIGHT = ["-blister_newton_kappa", 0]
# the deterministic 2D default of one rank, given explicitly
KEPT_LU = [a for key, value in stepping.KEPT_LU.items() for a in (f"-{key}", value)]
KEPT_LU += ["-blister_pc_rebuild_its", stepping.REBUILD_ITS]
NOISY_2D = ["-blister_N", 1, "-blister_realizations", 1, "-blister_noise_scheme", "implicit",
            "-blister_noise_dt", 0, "-ts_type", "theta", "-ts_adapt_type", "none"]  # + -blister_dt
MODEL_1D = ["-options_file", "options/n0.opts", "-blister_t_end", 1e-5, *TIGHT]
MODEL_2D = ["-options_file", "options/n0_2d.opts", "-da_grid_x", 17, "-da_grid_y", 17,
            "-blister_t_end", 1e-6, *TIGHT]


def final_heights(tmp_path, name, args, ranks=1):
    out = tmp_path / f"{name}.h5"
    r = run_cli(*args, "-blister_quiet", "-blister_save", "linear", "-blister_nsave", 1,
                "-blister_output", out, ranks=ranks, timeout=300)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        return f["snapshots/h"][-1]


@pytest.mark.parametrize("model, stack, ranks", [
    pytest.param(model, stack, ranks, marks=[pytest.mark.mpi] if ranks > 1 else [])
    for model in ("1D", "2D")
    for stack, ranks in (("lagged_lu", 1), ("mg", 1), ("asm", 2), ("mg", 2), ("default", 1),
                         ("default", 2))])
def test_stack_gives_the_lu_solution(tmp_path, model, stack, ranks):
    """"default" is the code's own stack: in 2D GMRES with a kept LU (ASM on 2 ranks) of the
    BAIJ Jacobian, rebuilt after slow solves."""
    args = MODEL_1D if model == "1D" else MODEL_2D
    reference = final_heights(tmp_path, "lu", args + ["-options_file", "options/stack_lu.opts"])
    extra = [] if stack == "default" else ["-options_file", f"options/stack_{stack}.opts"]
    h = final_heights(tmp_path, stack, args + extra, ranks=ranks)
    assert np.abs(h - reference).max() < 1e-6 * np.abs(reference).max()


@pytest.mark.parametrize("ranks, args", [
    (1, ["-da_grid_x", 21, "-da_grid_y", 21, "-blister_t_end", 4.8e-5, *NOISY_2D,
         "-blister_dt", 1.6e-6]),
    pytest.param(2, ["-da_grid_x", 41, "-da_grid_y", 41, "-blister_t_end", 1e-2],
                 marks=pytest.mark.mpi)], ids=["noisy-ILU", "deterministic-ASM"])
def test_inexact_linear_solves_keep_the_mass(tmp_path, ranks, args):
    """GMRES to rtol 1e-2 with ILU(2) (the noisy default) or with ASM blocks (the
    deterministic default on 2 ranks) moves the mass by the linear residual's sum over the
    h rows; the post-solve correction (AnalyticJacobian.conserve_mass) keeps it to
    round-off (without it: 1.5e-9 and 1.3e-10 here)."""
    out = tmp_path / "mass.h5"
    r = run_cli("-options_file", "options/n0_2d.opts", *args, "-blister_quiet",
                "-blister_output", out, ranks=ranks, timeout=300)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        mass = f["diagnostics/mass"][:]
    assert mass.size > 10 and np.abs(mass / mass[0] - 1).max() < 1e-13


def test_pyamg_stack_runs_a_noisy_step_sequence(tmp_path):
    args = ["-options_file", "options/n8.opts", "-blister_noise_scheme", "implicit", "-blister_dt", 1e-6,
            "-da_grid_x", 41, "-blister_realizations", 1,
            "-blister_t_end", 5e-6, "-options_file", "options/stack_pyamg.opts"]
    h = final_heights(tmp_path, "pyamg", args)
    reference = final_heights(tmp_path, "lu", args[:-2])
    assert np.all(h > 0) and abs(h.sum() / reference.sum() - 1) < 1e-12
    assert np.abs(h - reference).max() < 1e-6 * reference.max()  # the same steps as LU


@pytest.mark.parametrize("args", [
    MODEL_1D + ["-da_grid_x", 101], MODEL_1D + ["-da_grid_x", 257],
    ["-options_file", "options/n0_2d.opts", "-da_grid_x", 21, "-da_grid_y", 21,
     "-blister_t_end", 1e-6, *TIGHT]], ids=["1D-101", "1D-257", "2D-21"])
def test_multigrid_takes_its_levels_from_any_grid_that_halves(tmp_path, args):
    """stack_mg.opts without -pc_mg_levels: 101 nodes (3 levels), 257 (7), 21^2 (3) give
    the LU solution."""
    reference = final_heights(tmp_path, "lu", args + ["-options_file", "options/stack_lu.opts"])
    h = final_heights(tmp_path, "mg", args + ["-options_file", "options/stack_mg.opts"])
    assert np.abs(h - reference).max() < 1e-6 * np.abs(reference).max()


@pytest.mark.parametrize("dim, nodes, bc, levels", [
    (1, 101, "pinned", 3), (1, 257, "pinned", 7), (2, 21, "pinned", 3), (2, 81, "pinned", 5),
    (2, 321, "pinned", 7), (2, 64, "periodic", 5)])
def test_multigrid_coarsens_to_at_least_4_cells(petsc_options, dim, nodes, bc, levels):
    """Without -pc_mg_levels: as many levels as the cells halve to, 4 to 7 cells a side
    left on the coarsest."""
    from petsc4py import PETSc

    from tsblister.grid import Grid

    petsc_options(da_grid_x=nodes, da_grid_y=nodes)
    grid = Grid(PETSc.COMM_SELF, dim, 1.0, bc, default_nodes=nodes)
    pc = PETSc.PC().create(PETSc.COMM_SELF)
    pc.setType(PETSc.PC.Type.MG)
    stepping.multigrid_levels(pc, grid)
    assert pc.getMGLevels() == levels


@pytest.mark.parametrize("ranks, noisy, expected", [
    (1, False, ["type: lu", "left preconditioning"]),
    pytest.param(2, False, ["type: asm"], marks=pytest.mark.mpi),
    (1, True, ["type: ilu", "2 levels of fill", "right preconditioning"]),
    pytest.param(2, True, ["type: asm", "type: ilu", "2 levels of fill", "right preconditioning"],
                 marks=pytest.mark.mpi)])
def test_default_2d_stack_follows_the_benchmark_unless_a_solver_is_given(ranks, noisy,
                                                                         expected):
    """Deterministic: GMRES with LU (ASM with LU blocks on 2 ranks); noisy: GMRES
    preconditioned on the right by ILU(2) (ASM with ILU(2) blocks)."""
    common = ["-options_file", "options/n0_2d.opts", "-da_grid_x", 17, "-da_grid_y", 17,
              "-blister_t_end", 3e-9, "-blister_quiet", "-ksp_view",
              *(NOISY_2D + ["-blister_dt", 1e-9] if noisy else [])]
    view = run_cli(*common, ranks=ranks).stdout
    assert "type: gmres" in view and all(e in view for e in expected)
    assert ("type: lu" in view) != noisy
    given = run_cli(*common, "-pc_type", "lu", "-ksp_type", "preonly").stdout
    assert "type: gmres" not in given and "type: lu" in given and "type: ilu" not in given


@pytest.mark.parametrize("ranks", [1, pytest.param(2, marks=pytest.mark.mpi)])
def test_noisy_default_stack_gives_the_lu_steps(tmp_path, ranks):
    """The noisy 2D default (ILU(2), an inexact preconditioner) follows the same noise path
    as Newton with exact LU solves, to Newton's tolerance."""
    flat = ["-options_file", "options/n0_2d.opts", "-da_grid_x", 17, "-da_grid_y", 17,
            "-blister_t_end", 2e-8]
    args = flat + NOISY_2D + ["-blister_dt", 1e-9]
    reference = final_heights(tmp_path, "lu", args + ["-options_file", "options/stack_lu.opts"])
    h = final_heights(tmp_path, "default", args, ranks=ranks)
    assert np.abs(h - reference).max() < 1e-6 * np.abs(reference).max()
    assert np.abs(h - final_heights(tmp_path, "flat", flat)).max() > 1e-4


def test_a_second_simulation_does_not_inherit_the_first_ones_stack(petsc_options):
    """The 2D default stack (GMRES, lagged LU) is put in the options database only while its
    TS reads it: a 1D TSStepper made afterwards in the same process gets the 1D default
    (PREONLY + LU), and nothing of the 2D stack is left in the database."""
    from petsc4py import PETSc

    from tsblister.options import read_options
    from tsblister.run import integrate
    from tsblister.steppers.ts import TSStepper

    petsc_options(da_grid_x=9, da_grid_y=9)
    two = TSStepper(PETSc.COMM_SELF, read_options({"blister_dim": "2", "blister_t_end": "1e-9",
                                                    "blister_quiet": "1"}))
    assert two.ts.getSNES().getKSP().getType() == "gmres"
    integrate(two)
    assert not PETSc.Options().hasName("ksp_type")
    assert not PETSc.Options().hasName("snes_lag_preconditioner")
    one = TSStepper(PETSc.COMM_SELF, read_options({"blister_dim": "1", "blister_quiet": "1"}))
    ksp = one.ts.getSNES().getKSP()
    assert ksp.getType() == "preonly" and ksp.getPC().getType() == "lu"


def test_a_failed_linear_solve_rebuilds_the_lagged_preconditioner(tmp_path):
    """jobs/fig2.sh's noisy run (41^2) with the deterministic 2D default of one rank (LU
    kept over steps under GMRES; the noisy default was this until ILU(2) replaced it): in
    realization 1 GMRES fails at t = 6.4e-6 with a factor of older steps. The retry must
    rebuild the factor; with it kept, every retry failed again and the run stopped
    (DIVERGED_STEP_REJECTED). A regression test on that noise path."""
    out = tmp_path / "fig2.h5"
    r = run_cli("-options_file", "options/n0_2d.opts", "-da_grid_x", 41, "-da_grid_y", 41,
                "-blister_N", 1, "-blister_realizations", 1, "-blister_realization_first", 1,
                "-blister_t_end", 6.6e-6, "-blister_dt", 1.6e-6, "-blister_noise_scheme",
                "implicit", "-ts_type", "theta", "-ts_adapt_type", "none", "-blister_nsave", 1,
                *KEPT_LU, "-blister_quiet", "-blister_output", out, timeout=300)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        assert f["interventions/snes_failures"][-1] > 0  # the path still meets the failure


@pytest.mark.parametrize("noisy", [False, True], ids=["deterministic", "noisy"])
def test_the_kept_preconditioner_is_rebuilt_after_slow_solves_only(petsc_options, noisy):
    """The 2D defaults keep the preconditioner's matrix over Newton iterations and steps
    and refresh it only after a linear solve of REBUILD_ITS (noisy: NOISY_REBUILD_ITS)
    iterations more than the first after the last refresh: fewer factorizations than
    Jacobians, and no solve much slower than the threshold."""
    from petsc4py import PETSc

    from tsblister.options import read_options
    from tsblister.run import integrate
    from tsblister.steppers.ts import TSStepper
    from tsblister.steppers.ts import REBUILD_ITS

    petsc_options(da_grid_x=17, da_grid_y=17)
    noise = NOISY_2D + ["-blister_dt", 1e-9, "-blister_t_end", 3e-8]
    sim = TSStepper(PETSc.COMM_SELF, read_options({
        "blister_dim": "2", "blister_t_end": "1e-6", "blister_quiet": "1",
        **({k[1:]: str(v) for k, v in zip(noise[::2], noise[1::2])} if noisy else {})}))
    assert sim.ts.getSNES().getKSP().getPC().getType() == ("ilu" if noisy else "lu")
    jac = sim.ts.getIJacobian()[2][0]
    its = []
    sim.ts.getSNES().getKSP().setMonitor(lambda ksp, it, rnorm: its.append(it) if it else None)
    integrate(sim)
    newton = sim.ts.getSNESIterations()
    assert sim.ts.getStepNumber() > 10 and 0 < jac.refreshed < newton / 2
    assert sim.ts.getKSPIterations() <= (REBUILD_ITS + 1) * newton


@pytest.mark.parametrize("args, message", [
    (["-ksp_type", "preonly", "-pc_type", "lu", "-blister_pc_rebuild_its", 4], "preonly"),
    (["-blister_jacobian", "fd", "-blister_pc_rebuild_its", 4], "analytic"),
    (["-ksp_type", "gmres", "-pc_type", "mg", "-pc_mg_galerkin", "pmat",
      "-blister_pc_rebuild_its", 2], "-pc_mg_galerkin pmat"),
    (["-ksp_type", "gmres", "-pc_type", "mg", "-pc_mg_galerkin", "none"], "-pc_mg_galerkin none")])
def test_a_kept_preconditioner_refuses_what_it_cannot_run(args, message):
    r = run_cli("-options_file", "options/n0_2d.opts", "-da_grid_x", 9, "-da_grid_y", 9,
                "-blister_t_end", 1e-8, "-blister_quiet", *args)
    assert r.returncode == 2 and message in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_multigrid_gets_galerkin_coarse_operators_unless_told(tmp_path):
    """-pc_type mg alone (PETSc's default would rediscretize on the coarse DMDAs, for which
    there is no residual) and with a kept preconditioner matrix: -pc_mg_galerkin both, and
    the LU solution."""
    reference = final_heights(tmp_path, "lu", MODEL_2D + ["-options_file", "options/stack_lu.opts"])
    for name, extra in (("plain", []), ("kept", ["-blister_pc_rebuild_its", 2])):
        h = final_heights(tmp_path, name, MODEL_2D + ["-ksp_type", "gmres", "-ksp_rtol", 1e-8,
                                                      "-pc_type", "mg", *extra])
        assert np.abs(h - reference).max() < 1e-6 * np.abs(reference).max()


def newton_run(petsc_options, kappa, **params):
    """(final h, Newton iterations, steps, Jacobian assemblies) of an in-process 1D run at
    -blister_newton_kappa."""
    from petsc4py import PETSc

    from tsblister.options import read_options
    from tsblister.run import integrate
    from tsblister.steppers.ts import TSStepper

    petsc_options(da_grid_x=101)
    sim = TSStepper(PETSc.COMM_SELF, read_options({
        "blister_quiet": "1", "blister_newton_kappa": str(kappa),
        **{f"blister_{k}": str(v) for k, v in params.items()}}))
    integrate(sim)
    h = sim.ts.getSolution().getArray().reshape(-1, 3)[:, 0].copy()
    assembled = sim.ts.getIJacobian()[2][0].assembled
    return h, sim.ts.getSNESIterations(), sim.ts.getStepNumber(), assembled


def test_newton_stops_at_kappa_times_the_step_tolerance_on_adaptive_steps(petsc_options):
    """On adaptive steps Newton stops once the error left in h is below kappa (atol + rtol
    max |h|) (the TS defaults rtol = atol = 1e-4): fewer iterations than to htol, and h
    within that bound per step of the run to htol."""
    tight, tight_its, _, _ = newton_run(petsc_options, 0, t_end=1e-3)
    kappa = 0.01
    loose, loose_its, steps, _ = newton_run(petsc_options, kappa, t_end=1e-3)
    assert loose_its < 0.9 * tight_its
    assert np.abs(loose - tight).max() <= steps * kappa * (1e-4 + 1e-4 * np.abs(tight).max())


NOISY = dict(N=8, dt=1e-7, t_end=1e-6, noise_scheme="implicit", realizations=1)


def test_newton_kappa_leaves_fixed_steps_alone(petsc_options):
    """A noisy run has no error tolerance: kappa changes nothing, to the bit."""
    a, a_its, _, _ = newton_run(petsc_options, 0, **NOISY)
    b, b_its, _, _ = newton_run(petsc_options, 0.5, **NOISY)
    assert a_its == b_its and np.array_equal(a, b)


def test_newton_keeps_its_jacobian_over_iterations_that_barely_move_h(petsc_options):
    """-blister_jacobian_reuse: fewer assemblies than Newton iterations, and the solution of
    Newton with a fresh Jacobian at every iteration, to the Newton tolerance htol max |h|
    (twice per step, once for each run)."""
    htol = 1e-8
    fresh, _, steps, fresh_assembled = newton_run(petsc_options, 0, jacobian_reuse=0,
                                                  newton_htol=htol, **NOISY)
    kept, _, _, kept_assembled = newton_run(petsc_options, 0, jacobian_reuse=1e-3,
                                            newton_htol=htol, **NOISY)
    assert kept_assembled < 0.9 * fresh_assembled
    assert np.abs(kept - fresh).max() <= steps * 2 * htol * np.abs(fresh).max()


class _Newton:
    """The parts of a SNES that stepping.NewtonTest reads: the tolerances, the solution,
    and the last update (set by `update`, in h only)."""

    def __init__(self, max_it=50):
        from petsc4py import PETSc

        self.da = PETSc.DMDA().create([11], dof=3, stencil_width=1, comm=PETSc.COMM_SELF)
        self.solution, self.last = self.da.createGlobalVec(), self.da.createGlobalVec()
        self.solution.getArray().reshape(-1, 3)[:, 0] = 1.0  # max |h| = 1
        self.ksp = PETSc.KSP().create(PETSc.COMM_SELF)
        self.max_it = max_it

    def update(self, size):
        self.last.set(0.0)
        self.last.getArray().reshape(-1, 3)[3, 0] = -size

    def getTolerances(self):
        return 0.0, 0.0, 0.0, self.max_it

    def getKSP(self):
        return self.ksp

    def getSolution(self):
        return self.solution

    def getSolutionUpdate(self):
        return self.last


def newton_reasons(updates, htol=1e-8, max_it=50):
    """NewtonTest's verdicts on a Newton solve whose updates of h have these sizes."""
    snes = _Newton(max_it)
    test = stepping.NewtonTest(snes.da, htol)
    reasons = [test(snes, 0, (0.0, 0.0, 1.0))]
    for it, size in enumerate(updates, start=1):
        snes.update(size)
        reasons.append(test(snes, it, (0.0, 0.0, 1.0)))
    return [int(r) for r in reasons]


def test_newton_gives_up_when_it_stops_contracting():
    """Hairer and Wanner's test, both halves: quadratic convergence is accepted once the
    estimated error (update rate/(1 - rate)) is below htol max |h|. Two iterations in a row
    whose update did not shrink, or whose rate cannot reach htol in the iterations left to
    -snes_max_it (rate 0.9: 0.9^47 of the estimated 7e-2 is 5e-4), are divergence
    (DIVERGED_DTOL) at the second of them, not at -snes_max_it; one alone is not."""
    from petsc4py import PETSc

    R = PETSc.SNES.ConvergedReason
    go, done, diverged = int(R.ITERATING), int(R.CONVERGED_SNORM_RELATIVE), int(R.DIVERGED_DTOL)
    assert newton_reasons([1e-2, 1e-3, 1e-6]) == [go, go, go, done]
    assert newton_reasons([1e-2, 5e-3, 6e-3, 7e-3]) == [go, go, go, go, diverged]
    assert newton_reasons([1e-2, 9e-3, 8.1e-3]) == [go, go, go, diverged]
    assert newton_reasons([1e-2, 5e-3, 6e-3, 1e-4, 1e-8]) == [go, go, go, go, go, done]
    assert newton_reasons([1e-2, 5e-3, 2.5e-3]) == [go, go, go, go]  # 0.5^47 reaches it
    assert newton_reasons([1e-2, 5e-3, 2.5e-3], max_it=10) == [go, go, go, diverged]
    assert newton_reasons([1e-2, 2e-2, 4e-2], max_it=3) == [go, go, go, int(R.DIVERGED_MAX_IT)]
