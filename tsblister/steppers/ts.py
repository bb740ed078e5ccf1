"""The PETSc TS: implicit theta or BDF on the three-field DAE, SNES Newton, FD coloring.

Defaults are set here and everything can be overridden from an options file
(-ts_type, -ts_theta_theta, -ts_bdf_order, -ts_adapt_type, -snes_*, -ksp_*, -pc_*):

- N = 0: TSBDF, order 3, adaptive (basic controller), error estimate on h only: the psi
  and p entries get atol = rtol = 0, which PETSc's weighted norm skips (their scale is many
  orders above h, and they follow from h anyway).
- N > 0: Crank-Nicolson (TSTHETA, theta 0.5) with the fixed step -blister_dt; BDF and
  adaptive steps are refused with a message. Theta steps use the end-point form, but for
  -blister_noise_scheme ts_midpoint, which is the midpoint form (its noise is evaluated at
  the stage). (Deterministic theta runs keep PETSc's midpoint form.)
- Newton with the plain full step (`-snes_linesearch_type basic`): the default
  backtracking line search stalls on rows of very different scales. For the same reason
  the convergence test (`NewtonTest`) replaces PETSc's step test |dU| < stol |U|, which
  mixes h with p (10^4 to 10^8 times larger) and declared Newton converged at iteration 0
  on noisy states, by a test on the update of h alone (-blister_newton_htol; on adaptive
  steps also -blister_newton_kappa of the step's error tolerance), with
  -snes_atol and -snes_max_it as PETSc has them; -snes_rtol is not used. -snes_stol is
  0: NEWTONLS also reports SNORM convergence when the line search fails with
  |dU| < stol |U|, which accepted steps with h <= 0.
- Jacobian assembled analytically (jacobian.py; -blister_jacobian fd: finite-difference
  coloring of the DMDA stencil, SNES colors the DM matrix), in 3 x 3 node blocks (BAIJ) in
  2D, and kept over Newton iterations that barely move h (-blister_jacobian_reuse). Linear
  solver: the stack docs/performance.md found fastest (`default_linear_solver`),
  unless -ksp_type or -pc_type say otherwise; in 2D its preconditioner is kept over Newton
  iterations and steps (-blister_pc_rebuild_its).
- A failed Newton solve is retried with a smaller step (TSAdapt), without limit on the
  count; the run stops when the step falls below -ts_adapt_dt_min. Newton fails as soon as
  it stops contracting (`NewtonTest`), not only at -snes_max_it.
"""

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..checkpoint import scatter_state
from ..grid import H, Grid
from ..model import Blister
from ..noise import PositivityError, dyadic_step, make_noise, next_step
from ..options import InputError
from ..run import Interrupted, RunStopped
from ..schedule import save_times

ONE_STEP = (PETSc.TS.Type.THETA, PETSc.TS.Type.BEULER, PETSc.TS.Type.CN)


class SolverDefaults:
    """The default solver options of one TS. They go into the options database only while
    that TS reads them: its setFromOptions, and the set-up of its first step for the two that
    PETSc reads late (-sub_pc_type of PCASM, -snes_fd_color_use_mat); `clear` then takes
    them out, so the next TS of the process starts from the user's options alone. A key the
    user gave is never touched."""

    def __init__(self):
        self.keys = []

    def set(self, key, value):
        opts = PETSc.Options()
        if not opts.hasName(key):
            opts.setValue(key, value)
            self.keys.append(key)

    def clear(self):
        opts = PETSc.Options()
        for key in self.keys:
            opts.delValue(key)
        self.keys = []


def make_ts(problem, params):
    """(ts, its SolverDefaults: clear them after the first step)."""
    da = problem.grid.da
    defaults = SolverDefaults()
    ts = PETSc.TS().create(comm=da.comm)
    ts.setDM(da)
    ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
    noisy = params["N"] > 0
    ts.setType(PETSc.TS.Type.THETA if noisy else PETSc.TS.Type.BDF)
    if noisy:
        ts.setTheta(0.5)
        fixed_step_for_noise(defaults)
        if params["noise_scheme"] != "ts_midpoint" and params["noise_dt"] and \
                abs(params["noise_dt"] - params["dt"]) > 1e-12 * params["dt"]:
            raise InputError(f"-blister_noise_dt {params['noise_dt']:g}: the TS noise schemes "
                             "draw one increment per -blister_dt; Brownian-bridge levels need "
                             "-blister_noise_scheme ts_midpoint, metropolis or midpoint")
    ts.setIFunction(problem.ifunction, da.createGlobalVec())
    ts.setTime(0.0)
    ts.setTimeStep(params["dt"])
    ts.setMaxTime(params["t_end"])
    ts.setMaxSteps(2**31 - 1)
    ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
    ts.setMaxSNESFailures(-1)
    ts.setErrorIfStepFails(False)
    ts.setTolerances(rtol=1e-4, atol=1e-4)
    snes = ts.getSNES()
    snes.getLineSearch().setType(PETSc.SNESLineSearch.Type.NONE)  # "basic"
    test = NewtonTest(da, params["newton_htol"])
    snes.setConvergenceTest(test)
    # stol must be 0: NEWTONLS declares "CONVERGED_SNORM_RELATIVE" whenever the line search
    # fails (e.g. a NaN residual from h <= 0) and |dU| < stol |U|, and |U| is dominated by p.
    snes.setTolerances(stol=0.0)
    if not noisy:
        defaults.set("ts_bdf_order", str(BDF_ORDER))
    block_matrices(problem.grid)
    kept_its = default_linear_solver(snes.getKSP(), problem.grid, defaults, noisy)
    rebuild_its = params["pc_rebuild_its"]
    if rebuild_its < 0:
        rebuild_its = kept_its if params["jacobian"] == "analytic" else 0
    if params["jacobian"] == "analytic":
        from ..jacobian import set_analytic_jacobian
        set_analytic_jacobian(ts, problem, rebuild_its, test, params["jacobian_reuse"])
    elif rebuild_its:
        raise InputError(f"-blister_pc_rebuild_its {rebuild_its}: needs -blister_jacobian "
                         "analytic")
    elif params["jacobian_pattern"] != "full":
        raise InputError("-blister_jacobian_pattern exact: needs -blister_jacobian analytic")
    elif problem.grid.periodic:
        # The coloring of periodic DMDAs is only right for some node counts; coloring
        # through the assembled matrix structure is right for all.
        defaults.set("snes_fd_color_use_mat", "1")
    galerkin_multigrid(defaults, rebuild_its)
    midpoint = noisy and params["noise_scheme"] == "ts_midpoint"
    if midpoint:
        defaults.set("ts_theta_endpoint", "false")
    ts.setFromOptions()
    if midpoint:
        check_midpoint(ts)
    elif noisy and ts.getType() in ONE_STEP and not PETSc.Options().hasName("ts_theta_endpoint"):
        # With noise, solve for the end point of a theta step, so that the accepted state is
        # the one whose positivity the residual checked (the midpoint form extrapolates
        # 2 X - X0 from it). Deterministic runs keep the midpoint form: its adaptive error
        # estimate is sharper (H within 4e-5 against 4e-3 of a tight run, options/n0.opts).
        ts.setThetaEndpoint(True)
    if noisy:
        check_one_step(ts)
    if rebuild_its and snes.getKSP().getType() == PETSc.KSP.Type.PREONLY:
        raise InputError(f"-blister_pc_rebuild_its {rebuild_its}: a kept preconditioner needs "
                         "a Krylov method (-ksp_type gmres), not preonly")
    multigrid_levels(snes.getKSP().getPC(), problem.grid)
    if adaptive(ts) and params["newton_kappa"]:
        rtol, atol = ts.getTolerances()
        test.step_tolerance = (params["newton_kappa"] * atol, params["newton_kappa"] * rtol)
    restrict_tolerances_to_h(ts, da)
    return ts, defaults


def galerkin_multigrid(defaults, kept):
    """-pc_type mg: the coarse operators come from Galerkin products (-pc_mg_galerkin both
    unless given), since the problem has no coarse-grid residual to rediscretize on (PCMG
    would call the residual with a coarse vector). `pmat` suffices while the operator is
    the preconditioner's matrix, not with a kept preconditioner (`kept` > 0)."""
    opts = PETSc.Options()
    if opts.getString("pc_type", "") != "mg":
        return
    if not opts.hasName("pc_mg_galerkin"):
        defaults.set("pc_mg_galerkin", "both")
        return
    value = opts.getString("pc_mg_galerkin") or "both"
    if value == "both" or (value == "pmat" and not kept):
        return
    need = ("both (-blister_pc_rebuild_its keeps a separate preconditioner matrix)" if kept
            else "pmat or both")
    raise InputError(f"-pc_mg_galerkin {value}: the coarse operators must be Galerkin products "
                     f"(tsblister has no coarse-grid residual); use -pc_mg_galerkin {need}")


def multigrid_levels(pc, grid):
    """PCMG coarsens the DMDA by halving. Without -pc_mg_levels, take as many levels as
    the grid halves to with at least 4 cells a side on the coarsest, so the coarse solve
    stays small on fine grids; refuse, with one line, levels the grid cannot give (PETSc
    would stop with an error code at the first solve)."""
    if pc.getType() != PETSc.PC.Type.MG:
        return
    opts = PETSc.Options(pc.getOptionsPrefix() or "")
    cells = [n if grid.periodic else n - 1 for n in grid.sizes]
    if not opts.hasName("pc_mg_levels"):
        fits = [k for k in range(1, max(cells).bit_length() + 1)
                if all(c % 2 ** (k - 1) == 0 and c // 2 ** (k - 1) >= 4 for c in cells)]
        if max(fits, default=1) < 2:
            raise InputError(f"-pc_type mg: {'x'.join(map(str, grid.sizes))} nodes do not "
                             "halve even once (nodes - 1 odd); use an odd node count or "
                             "the default solvers")
        pc.setMGLevels(max(fits))
        return
    levels = opts.getInt("pc_mg_levels", 1)
    step = 2 ** (levels - 1)
    for n in grid.sizes:
        cells = n if grid.periodic else n - 1
        if cells % step or cells // step < 2:
            fit = sorted({(cells // step) * step, -(-cells // step) * step} - {0})
            nodes = [c if grid.periodic else c + 1 for c in fit if c // step >= 2]
            raise InputError(f"-pc_mg_levels {levels}: {n} nodes per side do not halve "
                             f"{levels - 1} times ({'' if grid.periodic else 'n - 1 = '}{cells} "
                             f"is not a multiple of {step}, at least {2 * step}); use fewer "
                             f"levels or {' or '.join(map(str, nodes)) or 'more'} nodes")


# The stacks docs/performance.md found fastest (used unless -ksp_type or -pc_type is given):
# 1D: LU at every Newton iteration (PCREDUNDANT on several ranks: PETSc's LU is serial);
# 2D on 1 rank: GMRES preconditioned by LU of the 3 x 3 block (BAIJ) Jacobian, the factor
# kept over Newton iterations and steps until a solve takes REBUILD_ITS iterations more than
# the first one after the last factorization (jacobian.py); 2D on several ranks: the same
# with additive Schwarz, LU blocks and a wide overlap (fewer iterations, so fewer rebuilds).
# GMRES stops at rtol 1e-2: NewtonTest judges the update by its measured contraction, so a
# loose linear solve costs at most a Newton iteration, and a kept factor then lasts about
# three times as many solves (81^2 to t = 1e-2: 14 factorizations instead of 45).
# 2D noisy steps: GMRES with ILU(2) of the block Jacobian (ASM with ILU(2) blocks on
# several ranks), the factor kept as the LU is, until a solve takes NOISY_REBUILD_ITS
# iterations more. A noisy step is fixed and short (dt h^3/dx^4 of order 1 or less, where
# adaptive deterministic steps reach 10^2 and more), so the shifted identity on h dominates
# its Jacobian: an incomplete factor, whose solves cost a tenth of the LU's, needs few more
# iterations, and one factor serves tens of steps. GMRES is preconditioned on the right, so
# that rtol applies to the true residual, whose h rows (shift times the error in h) weigh
# most; on the left it applies to the preconditioned residual, an error estimate dominated
# by p (10^4 to 10^8 times h), and at 321^2 Newton then took 7 to 14 iterations a step
# instead of 6 (docs/performance.md).
REBUILD_ITS = 6
NOISY_REBUILD_ITS = 2
BDF_ORDER = 3  # deterministic runs: fewer steps than 2, 4 or 5 on the 2D blister
GMRES = {"ksp_type": "gmres", "ksp_rtol": "1e-2", "ksp_max_it": "200"}
KEPT_LU = {**GMRES, "ksp_max_it": "100", "pc_type": "lu"}
ASM = {**GMRES, "pc_type": "asm", "pc_asm_overlap": "12", "sub_pc_type": "lu"}
NOISY_GMRES = {**GMRES, "ksp_pc_side": "right"}
NOISY_ILU = {**NOISY_GMRES, "pc_type": "ilu", "pc_factor_levels": "2"}
NOISY_ASM = {**NOISY_GMRES, "pc_type": "asm", "pc_asm_overlap": "4", "sub_pc_type": "ilu",
             "sub_pc_factor_levels": "2"}


BLOCK_PCS = ("lu", "asm", "bjacobi", "redundant", "ilu", "none")


def block_matrices(grid):
    """2D: the DMDA's matrices in 3 x 3 node blocks (BAIJ), which PETSc's LU factors and
    solves about twice as fast as AIJ (docs/performance.md), unless -dm_mat_type is given or
    the PC needs AIJ (Galerkin multigrid's PtAP, pyamg). 1D DMDAs have no BAIJ matrices."""
    opts = PETSc.Options()
    if (grid.dim == 2 and not opts.hasName("dm_mat_type")
            and opts.getString("pc_type", "lu") in BLOCK_PCS):
        grid.da.setMatType(PETSc.Mat.Type.BAIJ)


def default_linear_solver(ksp, grid, defaults, noisy=False):
    """Set the default stack of the grid's dimension, rank count and, in 2D, noise (2D:
    through `defaults`, since petsc4py cannot set the sub-solver options on the objects); a
    given -ksp_type or -pc_type replaces the whole default. Returns the stack's
    -blister_pc_rebuild_its (0: its preconditioner is rebuilt at every Jacobian)."""
    opts = PETSc.Options()
    if opts.hasName("ksp_type") or opts.hasName("pc_type"):
        return 0
    parallel = grid.da.comm.getSize() > 1
    if grid.dim == 2:
        if noisy:
            stack = NOISY_ASM if parallel else NOISY_ILU
        else:
            stack = ASM if parallel else KEPT_LU
        for key, value in stack.items():
            defaults.set(key, value)
        return NOISY_REBUILD_ITS if noisy else REBUILD_ITS
    ksp.setType(PETSc.KSP.Type.PREONLY)
    ksp.getPC().setType(PETSc.PC.Type.REDUNDANT if parallel else PETSc.PC.Type.LU)
    return 0


def fixed_step_for_noise(defaults):
    """Noise needs the fixed step -blister_dt: -ts_adapt_type none (petsc4py has no TSAdapt)."""
    opts = PETSc.Options()
    if opts.hasName("ts_adapt_type") and opts.getString("ts_adapt_type") != "none":
        raise InputError(f"-ts_adapt_type {opts.getString('ts_adapt_type')}: noise "
                         "(-blister_N > 0) needs the fixed step -blister_dt (-ts_adapt_type none)")
    defaults.set("ts_adapt_type", "none")


def check_midpoint(ts):
    """ts_midpoint is TSTHETA's midpoint rule: theta 1/2, the stage form (the residual holds
    the noise of the stage X = (h + y)/2)."""
    theta = ts.getType() == PETSc.TS.Type.THETA
    if not theta or ts.getTheta() != 0.5 or ts.getThetaEndpoint():
        got = (f"theta {ts.getTheta():g}, endpoint {ts.getThetaEndpoint()}" if theta else
               f"-ts_type {ts.getType()}")
        raise InputError("-blister_noise_scheme ts_midpoint: is TSTHETA's implicit midpoint "
                         "rule (-ts_type theta -ts_theta_theta 0.5 -ts_theta_endpoint false); "
                         f"got {got}")


def check_one_step(ts):
    """Noise needs a one-step method (docs/noise.md says why)."""
    if ts.getType() not in ONE_STEP:
        raise InputError(f"-ts_type {ts.getType()}: noise (-blister_N > 0) needs a one-step "
                         "method: TSBDF restarts its history after every noise increment (a "
                         "backward-Euler half step, then BDF2) and weighs a frozen source by "
                         "2/3; use -ts_type theta")


def adaptive(ts):
    """Whether the TS adapts its step (its error tolerances then mean something): TSBDF's
    default controller is basic, the one-step methods' is none."""
    default = "basic" if ts.getType() == PETSc.TS.Type.BDF else "none"
    return PETSc.Options().getString("ts_adapt_type", default) != "none"


def restrict_tolerances_to_h(ts, da):
    """Turn the scalar TS tolerances into vectors that weigh h only."""
    rtol, atol = ts.getTolerances()
    vectors = []
    for value in (atol, rtol):
        v = da.createGlobalVec()
        a = v.getArray().reshape(-1, 3)
        a[:] = 0.0
        a[:, H] = value
        vectors.append(v)
    ts.setTolerances(rtol=vectors[1], atol=vectors[0])


REUSE_RATE = 0.1  # -blister_jacobian_reuse: a slower contraction assembles J again


class NewtonTest:
    """SNES convergence: the error left in h after the last update <= htol max |h| (on
    adaptive steps, or <= kappa (atol + rtol max |h|) of the step's error tolerance), or
    |F| <= -snes_atol. The error is bounded by max |dh|, and from the second update on by
    the estimate max |dh| rate/(1 - rate), rate the contraction of the last two updates
    (Hairer and Wanner's test for simplified Newton, as in SciPy's BDF): Newton converges
    quadratically, so an update of 1e-10 following one of 1e-6 leaves about 1e-14, and
    the extra iteration the update test took there is saved.

    The same test declares divergence (DIVERGED_DTOL) after two iterations in a row whose
    update was no smaller than the one before it, or whose error, shrinking at the last
    rate, would still exceed the tolerance at -snes_max_it: TS then retries with a smaller
    step at once, instead of after -snes_max_it iterations that stagnate (a noisy 321^2
    step at dt 1e-9 did 50 with rates near 1, then converged in 7 on the halved step). One
    such iteration alone is not enough: a single multigrid cycle's contraction varies, and
    a 161^2 deterministic solve went on from a rate of 0.94 to converge.

    The residual of the h rows has a round-off floor set by p (|p| up to 10^8 on noisy
    states), so an absolute residual tolerance is either unreachable or meaningless, and a
    relative one (-snes_rtol, not used) is loose where the first residual is large. The
    update of h is what the solution is judged by. The mass does not depend on htol: the
    h rows are in conservation form, and the analytic Jacobian's KSP post-solve gives every
    Newton update the mass change of an exact solve (jacobian.AnalyticJacobian.conserve_mass).
    """

    def __init__(self, da, htol):
        self.da, self.htol = da, htol
        self.step_tolerance = None  # (kappa atol, kappa rtol) on adaptive steps
        self.comm = da.comm.tompi4py()
        self.last_update = self.max_h = self.rate = None
        self.stalled = 0  # iterations in a row that were too slow to reach the tolerance

    def _max_abs_h(self, vec):
        a = vec.getArray(readonly=True).reshape(-1, 3)[:, H]
        return self.comm.allreduce(float(np.abs(a).max()) if a.size else 0.0, op=MPI.MAX)

    def barely_moved(self, fraction):
        """Whether the last update of this Newton solve was <= fraction max |h| and, if
        there was one before it, at most REUSE_RATE times that one (Newton is converging
        fast)."""
        return (self.last_update is not None and self.last_update <= fraction * self.max_h
                and (self.rate is None or self.rate <= REUSE_RATE))

    def __call__(self, snes, it, norms):
        _, _, fnorm = norms
        R = PETSc.SNES.ConvergedReason
        _, atol, _, max_it = snes.getTolerances()
        if not np.isfinite(fnorm):
            return R.DIVERGED_FUNCTION_NANORINF
        if it == 0:
            ksp = snes.getKSP()
            if ksp.getConvergedReason() < 0:
                # The last linear solve failed, so Newton failed; a preconditioner lagged
                # over steps (-snes_lag_preconditioner_persists) would fail the retry the
                # same way: rebuild it from this solve's first Jacobian.
                ksp.getPC().reset()
            self.last_update = self.rate = None
            self.stalled = 0
            return R.CONVERGED_FNORM_ABS if fnorm <= atol else R.ITERATING
        if fnorm <= atol:
            return R.CONVERGED_FNORM_ABS
        update, last = self._max_abs_h(snes.getSolutionUpdate()), self.last_update
        self.last_update = update
        error = update
        self.rate = update / last if last else None
        if last and update < last:
            error = update * self.rate / (1.0 - self.rate)
        h = self.max_h = self._max_abs_h(snes.getSolution())
        tol = self.htol * h
        if self.step_tolerance:
            tol = max(tol, self.step_tolerance[0] + self.step_tolerance[1] * h)
        if error <= tol:
            return R.CONVERGED_SNORM_RELATIVE
        if it >= max_it:
            return R.DIVERGED_MAX_IT
        slow = self.rate is not None and (self.rate >= 1.0 or
                                          error * self.rate ** (max_it - it) > tol)
        self.stalled = self.stalled + 1 if slow else 0
        if self.stalled >= 2:
            return R.DIVERGED_DTOL
        return R.ITERATING


class TSStepper:
    """One member at a time through the PETSc TS of the run's options (make_ts), with the
    noise hooks of -blister_noise_scheme (noise.make_noise); the member's three fields are
    spread over the ranks of the DMDA, and rank 0 reports its heights."""

    shared = True

    def __init__(self, comm, params, group=(0, 1)):
        self.params, self.group = params, group
        self.kind = "ts"
        self.grid = Grid.of(comm, params)
        self.problem = Blister(self.grid, params)
        self.ts, self.solver_defaults = make_ts(self.problem, params)
        self.noise, self.pre_step, self.post_noise = (None, None, None)
        if params["N"] > 0:
            self.noise, self.pre_step, self.post_noise = make_noise(self.problem, params)
        self.step_after = dyadic_step if params["noise_scheme"] == "ts_midpoint" else next_step
        self.keeps_history = params["N"] == 0
        self.comm = self.grid.da.comm.tompi4py()
        self.work = self.grid.da.createGlobalVec()
        self.members, self.U, self.solving = [], None, False
        self._counted = (0, 0)  # the counts of the member restored from a checkpoint

    def rounds(self):
        """One realization a round; with G ensemble groups, group g takes first + g,
        first + g + G, ... (a round of the last pass may be empty)."""
        first, m = self.params["realization_first"], self.params["realizations"]
        color, groups = self.group
        ks = range(color, -(-m // groups) * groups, groups)
        return [np.array([first + k] if k < m else [], dtype=int) for k in ks]

    def start(self, members, state=None):
        p, ts = self.params, self.ts
        self.members = [int(r) for r in members]
        if not self.members:
            return
        U = self.U = self.problem.initial_state()
        self.problem.noise_source = None
        counted = (0, 0)
        if state is None:
            t0, step0, dt0 = 0.0, 0, p["dt"]
        else:
            a = state["attrs"]
            scatter_state(self.grid, state["arrays"].get("U"), U)
            t0, step0, dt0 = float(a["t"]), int(a["step"]), float(a["dt"])
            counted = (int(a["count_snes_failures"]), int(a["count_step_rejections"]))
        if self.noise is not None:
            self.noise.realization = self.members[0]
            self.noise.frozen_interval = None
            self.noise.limited_faces = 0
            if state is not None and self.comm.rank == 0:  # rank 0 carries the total
                self.noise.limited_faces = int(state["attrs"]["count_limited_faces"])
        ts.setTime(t0)
        ts.setStepNumber(step0)
        ts.setTimeStep(dt0)
        ts.setMaxTime(save_times(p)[-1])  # t_end, whole noise intervals when N > 0
        self._counted = counted

    def advance(self, after_step):
        """TSSolve to t_end; `after_step()` runs in the post-step hook, after the noise."""
        if not self.members:
            return
        p, ts = self.params, self.ts

        def post_step(ts):
            self.solver_defaults.clear()  # read by now, by this TS alone
            if self.post_noise is not None:
                self.post_noise(ts)
            if p["N"] > 0:  # on to the next interval boundary (ts_midpoint: the next node
                ts.setTimeStep(self.step_after(ts.getTime(), p["dt"]))  # of the tree)
            after_step()

        ts.setPreStep(self.pre_step)
        ts.setPostStep(post_step)
        self.solving = True
        try:
            ts.solve(self.U)
        except Exception as err:  # a hook's exception reaches us as the cause of a PETSc.Error
            cause = err.__cause__ if err.__cause__ is not None else err
            if isinstance(cause, PositivityError):
                raise RunStopped(f"realization {self.members[0]}: {cause}") from None
            if isinstance(cause, (Interrupted, RunStopped, KeyboardInterrupt)):
                raise cause from None
            raise
        finally:
            self.solving = False
            self.solver_defaults.clear()
        reason = ts.getConvergedReason()
        if reason < 0:
            raise RunStopped(f"realization {self.members[0]} stopped at t={self.time:.6e} "
                             f"after {self.step} steps: {_reason_name(reason)}")

    @property
    def time(self):
        return self.ts.getTime()

    @property
    def step(self):
        return self.ts.getStepNumber()

    @property
    def finished(self):
        return self.time >= self.ts.getMaxTime() * (1 - 1e-12)

    def at_boundary(self):
        """At a noise-interval boundary, where the state is U alone (always without noise)."""
        t, dt = self.time, self.params["dt"]
        return self.params["N"] == 0 or abs(t / dt - round(t / dt)) < 1e-6

    def heights(self, t):
        """h at t on rank 0: the solution, or the stepper's interpolation (TSInterpolate) at
        a save time the step crossed, so saving does not change the steps."""
        V = self.ts.getSolution() if self.solving else self.U
        if abs(t - self.time) > 1e-12 * self.time:
            self.ts.interpolate(t, self.work)
            V = self.work
        full = self.grid.natural_gather(V)
        return None if full is None else full[..., H][None]

    def interventions(self):
        """Cumulative counts of the current member, summed over the ranks (TSSolve counts
        its SNES failures and step rejections from 0)."""
        ts = self.ts
        limited = 0
        if self.noise is not None:
            limited = self.comm.allreduce(self.noise.limited_faces, op=MPI.SUM)
        failures, rejections = (ts.getSNESFailures(), ts.getStepRejections()) \
            if self.solving else (0, 0)
        counts = {"limited_faces": limited,
                  "snes_failures": failures + self._counted[0],
                  "step_rejections": rejections + self._counted[1],
                  "rejections": 0, "nonpositive": 0, "moves": 0}
        return {k: np.array([v]) for k, v in counts.items()}

    def state(self):
        U = self.grid.natural_gather(self.ts.getSolution() if self.solving else self.U)
        counts = {f"count_{k}": int(v[0]) for k, v in self.interventions().items()}
        if self.comm.rank != 0:
            return None
        return {"attrs": dict(t=self.time, step=self.step, dt=self.ts.getTimeStep(), **counts),
                "arrays": {"U": U}}

    def restart_history(self):
        self.ts.restartStep()

    def progress(self):
        ts = self.ts
        return f" dt={ts.getTimeStep():.3e} steps={ts.getStepNumber()} " \
               f"newton={ts.getSNESIterations()}"

    def describe(self):
        return f"mobility={self.params['mobility']} ts={self.ts.getType()}"


def _reason_name(reason):
    names = {v: k for k, v in vars(PETSc.TS.ConvergedReason).items() if isinstance(v, int)}
    return names.get(reason, str(reason))
