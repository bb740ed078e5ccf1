"""pyamg as a PETSc preconditioner (`-pc_type python -pc_python_type tsblister.preconditioners.PyAMG`).

The assembled Jacobian (serial AIJ) is handed to pyamg as a 3x3-block (h, psi, p per node)
BSR matrix, so that aggregation keeps the three fields of a node together; the near-null
space is one constant vector per field. One V-cycle per application. Options, under the
PC's prefix (usually none):

  -pc_pyamg_method sa|rootnode    smoothed or root-node aggregation (default sa)
  -pc_pyamg_cycle V|W             cycle type (default V)
  -pc_pyamg_max_coarse n          size of the coarsest level (default 300)

The hierarchy is rebuilt whenever PETSc sets the preconditioner up again (every Newton
iteration unless -snes_lag_preconditioner says otherwise).
"""

import numpy as np
from petsc4py import PETSc

DOF = 3


class PyAMG:
    def __init__(self):
        self.hierarchy = None

    def _options(self, pc):
        opts = PETSc.Options(pc.getOptionsPrefix() or "")
        method = opts.getString("pc_pyamg_method", "sa")
        cycle = opts.getString("pc_pyamg_cycle", "V")
        max_coarse = opts.getInt("pc_pyamg_max_coarse", 300)
        if method not in ("sa", "rootnode"):
            raise ValueError(f"-pc_pyamg_method {method}: expected sa or rootnode")
        if cycle not in ("V", "W"):
            raise ValueError(f"-pc_pyamg_cycle {cycle}: expected V or W")
        return method, cycle, max_coarse

    def setUp(self, pc):
        import scipy.sparse as sp
        try:
            import pyamg
        except ImportError:
            raise ImportError("the pyamg preconditioner needs pyamg: "
                              "pip install 'tsblister[amg]'") from None

        if pc.getComm().getSize() > 1:
            raise ValueError("the pyamg preconditioner is serial (use options/stack_asm.opts "
                             "or options/stack_mg.opts on several ranks)")
        method, self.cycle, max_coarse = self._options(pc)
        _, P = pc.getOperators()
        indptr, indices, data = P.getValuesCSR()
        n = P.getSize()[0]
        A = sp.csr_matrix((data, indices, indptr), shape=(n, n)).tobsr(blocksize=(DOF, DOF))
        B = np.kron(np.ones((n // DOF, 1)), np.eye(DOF))
        build = (pyamg.smoothed_aggregation_solver if method == "sa"
                 else pyamg.aggregation.rootnode_solver)
        self.hierarchy = build(A, B=B, symmetry="nonsymmetric", max_coarse=max_coarse)

    def apply(self, pc, x, y):
        b = x.getArray(readonly=True)
        y.setArray(self.hierarchy.solve(b, x0=np.zeros_like(b), tol=1e-300, maxiter=1,
                                        cycle=self.cycle))
