"""The grid of the batched schemes as sparse matrices: nodes, faces, the face gradient G,
the compact Laplacian and the circulations (the face moves that move no mass)."""

import numpy as np
import scipy.sparse as sp


def matvec(M, x):
    """M x for a sparse M and a batch of vectors x (members, columns of M)."""
    return (M @ x.T).T


class Lattice:
    """Nodes, faces and the compact Laplacian of the whole grid, as sparse matrices.

    Nodes are numbered in natural order (x fastest). A face joins a node to its east (x)
    or north (y) neighbour; with the pinned boundary only faces between two free nodes
    carry flux, as in model.py.
    """

    def __init__(self, sizes, spacing, periodic):
        self.sizes, self.spacing, self.periodic = tuple(sizes), tuple(spacing), periodic
        self.dim = len(sizes)
        self.dV = float(np.prod(spacing))
        shape = tuple(reversed(self.sizes))  # numpy order (ny, nx)
        nodes = np.arange(int(np.prod(shape))).reshape(shape)
        free = np.ones(shape, bool)
        if not periodic:
            for axis in range(self.dim):
                idx = [slice(None)] * self.dim
                for side in (0, -1):
                    idx[axis] = side
                    free[tuple(idx)] = False
        self.shape, self.free = shape, free.ravel()
        index = np.full(nodes.size, -1)
        index[self.free] = np.arange(self.free.sum())
        self.n = n = int(self.free.sum())
        lo, hi, comp, dx, rows, cols, vals = [], [], [], [], [], [], []
        for axis in range(self.dim):  # numpy axis: 0 is y in 2D
            h = self.spacing[self.dim - 1 - axis]
            up = np.roll(nodes, -1, axis=axis)
            ok = np.ones(shape, bool)
            if not periodic:
                idx = [slice(None)] * self.dim
                idx[axis] = -1
                ok[tuple(idx)] = False
            a, b = nodes[ok], up[ok]
            rows += [a, b]
            cols += [b, a]
            vals.append(np.full(2 * a.size, 1.0 / h ** 2))
            keep = self.free[a] & self.free[b]
            lo.append(a[keep])
            hi.append(b[keep])
            comp.append(np.full(keep.sum(), 0 if axis == self.dim - 1 else 1))
            dx.append(np.full(keep.sum(), h))
        rows.append(nodes.ravel())
        cols.append(nodes.ravel())
        vals.append(np.full(nodes.size, -sum(2.0 / h ** 2 for h in self.spacing)))
        lap = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                            shape=(nodes.size, nodes.size))
        self.lo, self.hi = np.concatenate(lo), np.concatenate(hi)
        self.component, self.dx = np.concatenate(comp), np.concatenate(dx)
        self.lap_free = lap[self.free][:, self.free].tocsr()
        self.lap_fixed = lap[self.free][:, ~self.free].tocsr()
        self.lo_free, self.hi_free = index[self.lo], index[self.hi]
        faces = np.arange(self.lo.size)
        self.G = sp.csr_matrix((np.concatenate([-1.0 / self.dx, 1.0 / self.dx]),
                                (np.concatenate([faces, faces]),
                                 np.concatenate([self.lo_free, self.hi_free]))),
                               shape=(self.lo.size, n))
        self.GT = self.G.T.tocsr()
        self.R = self._circulations(nodes)

    def _circulations(self, nodes):
        """A basis R (faces x k) of the kernel of G^T, the face moves that move no mass:
        the circulation around each cell of four faces (one cell less when periodic, where
        they sum to zero) and, when periodic, a uniform flow along each axis. None when the
        kernel is empty (1D pinned)."""
        F, columns = self.lo.size, []
        face_of = np.full((self.dim, nodes.size), -1)  # face from a lower node, per axis
        face_of[self.component, self.lo] = np.arange(F)
        if self.dim == 2:
            east, north = (np.roll(nodes, -1, axis=a).ravel() for a in (1, 0))
            k = nodes.ravel()  # cell of lower-left node k: +x(k) +y(east) -x(north) -y(k)
            faces = np.stack([face_of[0, k], face_of[1, east[k]], face_of[0, north[k]],
                              face_of[1, k]])
            faces = faces[:, np.all(faces >= 0, axis=0)]
            if self.periodic:
                faces = faces[:, 1:]
            cells = np.broadcast_to(np.arange(faces.shape[1]), faces.shape)
            signs = np.broadcast_to(np.array([[1.0], [1.0], [-1.0], [-1.0]]), faces.shape)
            columns.append(sp.csr_matrix((signs.ravel(), (faces.ravel(), cells.ravel())),
                                         shape=(F, faces.shape[1])))
        if self.periodic:
            columns.append(sp.csr_matrix(np.eye(self.dim)[self.component]))
        if not columns:
            return None
        return (sp.diags(self.dx) @ sp.hstack(columns)).tocsr()  # G^T R = 0
