"""The PETSc TS: implicit theta or BDF on the three-field DAE, SNES Newton, FD coloring.

Defaults are set here and everything can be overridden from an options file
(-ts_type, -ts_theta_theta, -ts_bdf_order, -ts_adapt_type, -snes_*, -ksp_*, -pc_*):

- TSBDF, order 2, adaptive (basic controller), error estimate on h only: the psi and p
  entries get atol = rtol = 0, which PETSc's weighted norm skips (their scale is many
  orders above h, and they follow from h anyway).
- Newton with the plain full step (`-snes_linesearch_type basic`): the default
  backtracking line search stalls on rows of very different scales.
- Jacobian by finite-difference coloring of the DMDA stencil (no Jacobian is set; SNES
  colors the DM matrix), LU (`-pc_type redundant` with LU inside on several ranks).
- A failed Newton solve is retried with a smaller step (TSAdapt), without limit on the
  count; the run stops when the step falls below -ts_adapt_dt_min.
"""

from petsc4py import PETSc

from .grid import H


def make_ts(problem, params):
    da = problem.grid.da
    ts = PETSc.TS().create(comm=da.comm)
    ts.setDM(da)
    ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
    ts.setType(PETSc.TS.Type.BDF)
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
    restrict_tolerances_to_h(ts, da)
    return ts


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


def stepper_name(ts):
    """A short description such as 'bdf2' or 'theta(0.5)'."""
    kind = ts.getType()
    if kind == PETSc.TS.Type.BDF:
        return f"bdf{PETSc.Options().getInt('ts_bdf_order', 2)}"
    if kind in (PETSc.TS.Type.THETA, PETSc.TS.Type.BEULER, PETSc.TS.Type.CN):
        return f"theta({ts.getTheta():g})"
    return kind
