"""What a user would write instead: the h-only form of the deterministic model for SciPy.

h_t = div(m(h) grad lap lap h) with the boundary of tsblister's pinned rows: boundary h
fixed, psi = 0 on the boundary, no flux through the faces between a boundary node and its
inward neighbour. Vectorized numpy right-hand side; `solve_ivp(method="BDF")` with the
Jacobian's sparsity, so that SciPy builds it from grouped finite differences.
"""

import json
import sys
import time

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp


def entropy_mobility(a, b):
    return 2.0 * a * a * b * b / (a + b)


def _interior_laplacian(f, dx):
    """Compact Laplacian on the interior nodes of a full node array."""
    out = np.zeros_like(f)
    core = (slice(1, -1),) * f.ndim
    acc = -2.0 * f.ndim * f[core]
    for axis in range(f.ndim):
        for shift in (-1, 1):
            idx = [slice(1, -1)] * f.ndim
            idx[axis] = slice(1 + shift, f.shape[axis] - 1 + shift)
            acc = acc + f[tuple(idx)]
    out[core] = acc / dx ** 2
    return out


def rhs_factory(shape, dx):
    def rhs(t, y):
        h = y.reshape(shape)
        p = _interior_laplacian(_interior_laplacian(h, dx), dx)
        dhdt = np.zeros_like(h)
        inner = (slice(1, -1),) * h.ndim
        hi, pi = h[inner], p[inner]
        for axis in range(h.ndim):
            lo = [slice(None)] * h.ndim
            up = [slice(None)] * h.ndim
            lo[axis], up[axis] = slice(0, -1), slice(1, None)
            lo, up = tuple(lo), tuple(up)
            flux = entropy_mobility(hi[lo], hi[up]) * (pi[up] - pi[lo]) / dx
            d = np.zeros_like(hi)
            d[lo] += flux / dx
            d[up] -= flux / dx
            dhdt[inner] += d
        return dhdt.ravel()
    return rhs


def sparsity(shape):
    """Nonzero pattern of d(h_t)/dh: the 5-point (3-point) stencil applied three times."""
    n = int(np.prod(shape))
    index = np.arange(n).reshape(shape)
    rows, cols = [index.ravel()], [index.ravel()]
    for axis in range(len(shape)):
        lo = [slice(None)] * len(shape)
        up = [slice(None)] * len(shape)
        lo[axis], up[axis] = slice(0, -1), slice(1, None)
        a, b = index[tuple(lo)].ravel(), index[tuple(up)].ravel()
        rows += [a, b]
        cols += [b, a]
    S = sp.csr_matrix((np.ones(sum(r.size for r in rows)), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))
    return ((S @ S @ S) != 0).astype(float)


def initial_height(shape, L=1.0, eps=0.01):
    axes = [np.linspace(-L, L, m) for m in shape]
    r2 = sum(x ** 2 for x in np.meshgrid(*axes, indexing="ij"))
    return eps + 1.0 - np.tanh(50.0 * r2)


def solve(shape, t_end, t_eval, rtol=1e-4, atol=1e-6, L=1.0, eps=0.01):
    """(H at t_eval, wall seconds) of SciPy's BDF on this grid."""
    dx = 2.0 * L / (shape[0] - 1)
    h0 = initial_height(shape, L, eps).ravel()
    start = time.perf_counter()
    sol = solve_ivp(rhs_factory(shape, dx), (0.0, t_end), h0, method="BDF", t_eval=t_eval,
                    rtol=rtol, atol=atol, jac_sparsity=sparsity(shape), first_step=1e-9)
    wall = time.perf_counter() - start
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol.y.max(axis=0), wall


if __name__ == "__main__":
    # python bench/scipy_reference.py '{"shape": [81, 81], "t_eval": [...]}': one JSON line.
    case = json.loads(sys.argv[1])
    t_eval = case["t_eval"]
    shape = tuple(case["shape"])
    solve(shape, 1e-8, [0.0, 1e-8])  # warm-up: SciPy's lazy imports are not its solve time
    H, wall = solve(shape, t_eval[-1], t_eval)
    print(json.dumps({"H": [float(v) for v in H], "solve_s": wall}))
