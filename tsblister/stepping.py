"""The PETSc TS: implicit theta or BDF on the three-field DAE, SNES Newton, FD coloring.

Defaults are set here and everything can be overridden from an options file
(-ts_type, -ts_theta_theta, -ts_bdf_order, -ts_adapt_type, -snes_*, -ksp_*, -pc_*):

- N = 0: TSBDF, order 2, adaptive (basic controller), error estimate on h only: the psi and p
  entries get atol = rtol = 0, which PETSc's weighted norm skips (their scale is many
  orders above h, and they follow from h anyway).
- N > 0: Crank-Nicolson (TSTHETA, theta 0.5) with the fixed step -blister_dt; BDF and
  adaptive steps are refused with a message.
- Newton with the plain full step (`-snes_linesearch_type basic`): the default
  backtracking line search stalls on rows of very different scales. For the same
  reason -snes_stol is 0 (convergence by the residual only).
- Jacobian by finite-difference coloring of the DMDA stencil (no Jacobian is set; SNES
  colors the DM matrix), LU (`-pc_type redundant` with LU inside on several ranks).
- A failed Newton solve is retried with a smaller step (TSAdapt), without limit on the
  count; the run stops when the step falls below -ts_adapt_dt_min.
"""

from petsc4py import PETSc

from .grid import H
from .options import InputError

ONE_STEP = (PETSc.TS.Type.THETA, PETSc.TS.Type.BEULER, PETSc.TS.Type.CN)


def make_ts(problem, params):
    da = problem.grid.da
    ts = PETSc.TS().create(comm=da.comm)
    ts.setDM(da)
    ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
    noisy = params["N"] > 0
    ts.setType(PETSc.TS.Type.THETA if noisy else PETSc.TS.Type.BDF)
    if noisy:
        ts.setTheta(0.5)
        fixed_step_for_noise()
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
    # No step-size test: |dU| < stol |U| mixes h with p, which is 10^4 to 10^8 times larger,
    # and declared Newton converged at iteration 0 on noisy states.
    snes.setTolerances(stol=0.0)
    snes.getKSP().setType(PETSc.KSP.Type.PREONLY)
    # PETSc's own LU is serial; on several ranks each rank factors the whole system.
    parallel = da.comm.getSize() > 1
    snes.getKSP().getPC().setType(PETSc.PC.Type.REDUNDANT if parallel else PETSc.PC.Type.LU)
    if problem.grid.periodic:
        # The coloring of periodic DMDAs is only right for some node counts; coloring
        # through the assembled matrix structure is right for all.
        opts = PETSc.Options()
        if not opts.hasName("snes_fd_color_use_mat"):
            opts.setValue("snes_fd_color_use_mat", "1")
    ts.setFromOptions()
    if noisy:
        check_one_step(ts)
    restrict_tolerances_to_h(ts, da)
    return ts


def fixed_step_for_noise():
    """Noise needs the fixed step -blister_dt: -ts_adapt_type none (petsc4py has no TSAdapt)."""
    opts = PETSc.Options()
    if opts.hasName("ts_adapt_type") and opts.getString("ts_adapt_type") != "none":
        raise InputError(f"-ts_adapt_type {opts.getString('ts_adapt_type')}: noise "
                         "(-blister_N > 0) needs the fixed step -blister_dt (-ts_adapt_type none)")
    opts.setValue("ts_adapt_type", "none")


def check_one_step(ts):
    """Noise needs a one-step method (docs/noise.md says why)."""
    if ts.getType() not in ONE_STEP:
        raise InputError(f"-ts_type {ts.getType()}: noise (-blister_N > 0) needs a one-step "
                         "method: TSBDF restarts its history after every noise increment (a "
                         "backward-Euler half step, then BDF2) and weighs a frozen source by "
                         "2/3; use -ts_type theta")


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

