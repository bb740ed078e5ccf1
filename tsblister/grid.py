"""The structured grid: a DMDA with dof 3 (h, psi, p) on [-L, L]^dim, and its boundary.

Arrays handed to the model are numpy views shaped ([ny,] nx, 3) with x fastest, the DMDA's
memory order. `Grid.ghosted` returns the owned block with one ghost layer on every side:
from the neighbours (or the periodic image) where there is one, a copy of the edge node at
a physical boundary, where the model overwrites the rows anyway.
"""

import numpy as np
from petsc4py import PETSc

from .options import InputError

H, PSI, P = 0, 1, 2
FIELDS = ("h", "psi", "p")
MIN_NODES = 5


class Grid:
    def __init__(self, comm, dim, L, bc, default_nodes):
        periodic = bc == "periodic"
        btype = PETSc.DM.BoundaryType.PERIODIC if periodic else PETSc.DM.BoundaryType.NONE
        da = PETSc.DMDA().create(dim=dim, dof=3, sizes=(default_nodes,) * dim,
                                 boundary_type=(btype,) * dim,
                                 stencil_type=PETSc.DMDA.StencilType.STAR, stencil_width=1,
                                 comm=comm, setup=False)
        da.setOptionsPrefix("")
        da.setFromOptions()
        sizes = tuple(int(n) for n in da.getSizes())
        for axis, n in zip("xy", sizes):
            if n < MIN_NODES:
                raise InputError(f"-da_grid_{axis}: at least {MIN_NODES} nodes needed (got {n})")
        da.setUp()
        for i, f in enumerate(FIELDS):
            da.setFieldName(i, f)
        self.da, self.dim, self.L, self.periodic = da, dim, L, periodic
        self.sizes = sizes  # (nx,) or (nx, ny)
        self.spacing = tuple(2 * L / (n if periodic else n - 1) for n in sizes)
        self.dV = float(np.prod(self.spacing))
        ranges = da.getRanges()  # ((xs, xe), (ys, ye)) in global node indices
        granges = da.getGhostRanges()
        self.ranges = ranges
        # numpy order: y first. Shapes of the owned and the ghosted local block.
        self.owned_shape = tuple(e - s for s, e in reversed(ranges)) + (3,)
        self.local_shape = tuple(e - s for s, e in reversed(granges)) + (3,)
        # Extra padding at physical boundaries, where the DMDA keeps no ghost layer.
        pad = []
        for (s, e), (gs, ge) in zip(reversed(ranges), reversed(granges)):
            pad.append((1 - (s - gs), 1 - (ge - e)))
        self.pad = tuple(pad) + ((0, 0),)
        self.needs_pad = any(a or b for a, b in pad)
        self._padded = {}
        self.coordinates = [(-L + np.arange(s, e) * dx) for (s, e), dx in zip(ranges, self.spacing)]
        self.boundary_slabs = self._boundary_slabs()
        self.closed_faces = self._closed_faces()

    # ----- arrays -----
    @classmethod
    def of(cls, comm, params):
        """The grid of a run's -blister_ options (201 nodes in 1D, 81^2 in 2D unless
        -da_grid_x/-da_grid_y say otherwise)."""
        return cls(comm, params["dim"], params["L"], params["bc"],
                   default_nodes=201 if params["dim"] == 1 else 81)

    def owned(self, vec, readonly=True):
        """The owned block of a global Vec as ([ny,] nx, 3)."""
        return vec.getArray(readonly=readonly).reshape(self.owned_shape)

    def ghosted(self, vec, local):
        """Scatter `vec` into the local Vec and return the block with one ghost layer."""
        self.da.globalToLocal(vec, local)
        a = local.getArray(readonly=True).reshape(self.local_shape)
        if not self.needs_pad:
            return a
        # np.pad(a, self.pad, mode="edge") into one buffer per local Vec (np.pad costs
        # more than the 1D residual): the result is overwritten by the next call with the
        # same `local`, as the unpadded view is.
        out = self._padded.get(local.handle)
        if out is None:
            out = self._padded[local.handle] = np.empty(
                tuple(n + lo + hi for n, (lo, hi) in zip(a.shape, self.pad)))
        inner = tuple(slice(lo, lo + n) for n, (lo, _) in zip(a.shape, self.pad))
        out[inner] = a
        for axis, (lo, hi) in enumerate(self.pad[:-1]):
            edge = [slice(None)] * out.ndim
            if lo:
                edge[axis] = 0
                out[tuple(edge)] = out[tuple(edge[:axis] + [1] + edge[axis + 1:])]
            if hi:
                edge[axis] = -1
                out[tuple(edge)] = out[tuple(edge[:axis] + [-2] + edge[axis + 1:])]
        return out

    def mesh(self):
        """Coordinates of the owned nodes, broadcastable to ([ny,] nx)."""
        if self.dim == 1:
            return (self.coordinates[0],)
        x, y = self.coordinates
        return (x[None, :], y[:, None])

    def radius2(self):
        """|x|^2 on the owned nodes, shape ([ny,] nx)."""
        return sum(c ** 2 for c in self.mesh()) * np.ones(self.owned_shape[:-1])

    def quadrature_weights(self):
        """Trapezoidal weights of the owned nodes (uniform dV when periodic)."""
        w = np.full(self.owned_shape[:-1], self.dV)
        if not self.periodic:
            for axis_np, ((s, e), n) in enumerate(zip(reversed(self.ranges), reversed(self.sizes))):
                idx = [slice(None)] * self.dim
                if s == 0:
                    idx[axis_np] = 0
                    w[tuple(idx)] *= 0.5
                if e == n:
                    idx[axis_np] = -1
                    w[tuple(idx)] *= 0.5
        return w

    # ----- boundary -----
    def _boundary_slabs(self):
        """Owned boundary nodes and, for each, the index of its inward neighbour.

        Returns a list of (owned index, ghosted index of the inward neighbour). y sides come
        first so that a corner takes its x neighbour, which is itself an edge node.
        """
        if self.periodic:
            return []
        slabs = []
        for axis_np, ((s, e), n) in enumerate(zip(reversed(self.ranges), reversed(self.sizes))):
            for side, at_edge in ((0, s == 0), (-1, e == n)):
                if not at_edge:
                    continue
                own = [slice(None)] * self.dim
                nb = [slice(1, -1)] * self.dim
                own[axis_np] = side
                nb[axis_np] = 2 if side == 0 else -3
                slabs.append((tuple(own), tuple(nb)))
        return slabs

    def _closed_faces(self):
        """Faces between a boundary node and its inward neighbour: (numpy axis, face index).

        Face k of an axis lies between ghosted nodes k and k + 1; no mass crosses these.
        """
        if self.periodic:
            return []
        faces = []
        for axis_np, ((s, e), n) in enumerate(zip(reversed(self.ranges), reversed(self.sizes))):
            if s == 0:
                faces.append((axis_np, 1))
            if e == n:
                faces.append((axis_np, -2))
        return faces

    def boundary_mask(self):
        """True on owned nodes of the physical boundary."""
        mask = np.zeros(self.owned_shape[:-1], dtype=bool)
        for own, _ in self.boundary_slabs:
            mask[own] = True
        return mask

    def natural_gather(self, vec):
        """The whole field on rank 0 in natural order, shaped ([ny,] nx, 3); None elsewhere."""
        nat = self.da.createNaturalVec()
        self.da.globalToNatural(vec, nat)
        scatter, seq = PETSc.Scatter.toZero(nat)
        scatter.scatter(nat, seq, PETSc.InsertMode.INSERT, PETSc.ScatterMode.FORWARD)
        out = None
        if self.da.comm.getRank() == 0:
            out = seq.getArray(readonly=True).reshape(tuple(reversed(self.sizes)) + (3,)).copy()
        for obj in (scatter, seq, nat):
            obj.destroy()
        return out
