"""Conservative multiplicative noise N div(h^(3/2) eta), discretized on the faces.

For a step of size dt the increment is

    dh = N sqrt(dt / dV) D( sqrt(m_f) xi_f )

with one standard normal xi_f per face and direction, m_f the face mobility of the state
the increment starts from (Ito), D the divergence of the deterministic flux (difference of
the two face values of a node over dx), no noise through the closed boundary faces and no
change of the pinned boundary nodes. The face sum telescopes: mass is conserved exactly.

Random numbers: Philox4x32-10 (Salmon et al. 2011), evaluated as a pure function of
(counter = node index, step, realization; key = seed). The face east (north) of node g
takes normal 0 (1) of counter g, so every rank draws exactly the numbers of its own faces,
the same for any decomposition, and a restart at step n continues the same stream.

Positivity: a face flux that would take more than `1 - floor` of its donor node's height
out of it (summed over the donor's outgoing faces) is scaled down, for every outgoing face
of that donor by the same factor. Mass moves between the two nodes of a face, so the limiter
conserves mass exactly; each scaled face is counted.
"""

import numpy as np
from mpi4py import MPI
from numba import njit

from .grid import H
from .model import _pair, divergence
from .options import InputError

_MASK = np.uint64(0xFFFFFFFF)


def philox4x32(counter, key, rounds=10):
    """Philox4x32 on arrays: counter is 4 uint32 arrays, key 2 ints; returns 4 uint32 arrays."""
    words = np.broadcast_arrays(*(np.asarray(c, dtype=np.uint64) for c in counter))
    out = np.empty((4,) + words[0].shape, dtype=np.uint32)
    _philox_arrays(*(w.ravel() for w in words), np.uint64(int(key[0]) & 0xFFFFFFFF),
                   np.uint64(int(key[1]) & 0xFFFFFFFF), rounds, out.reshape(4, -1))
    return tuple(out)


@njit(cache=True)
def _philox(x0, x1, x2, x3, k0, k1, rounds):
    """The Philox rounds of one counter (uint64 words holding 32 bits; integer arithmetic,
    exact) under the key (k0, k1)."""
    m0, m1 = np.uint64(0xD2511F53), np.uint64(0xCD9E8D57)
    w0, w1, mask = np.uint64(0x9E3779B9), np.uint64(0xBB67AE85), np.uint64(0xFFFFFFFF)
    for _ in range(rounds):
        p0, p1 = m0 * x0, m1 * x2
        x0, x1, x2, x3 = ((p1 >> np.uint64(32)) ^ x1 ^ k0, p1 & mask,
                          (p0 >> np.uint64(32)) ^ x3 ^ k1, p0 & mask)
        k0, k1 = (k0 + w0) & mask, (k1 + w1) & mask
    return x0, x1, x2, x3


@njit(cache=True)
def _philox_arrays(c0, c1, c2, c3, k0, k1, rounds, out):
    """_philox of every counter k = (c0[k], c1[k], c2[k], c3[k]) into out[:, k]."""
    for k in range(c0.size):
        out[0, k], out[1, k], out[2, k], out[3, k] = _philox(c0[k], c1[k], c2[k], c3[k], k0,
                                                             k1, rounds)


@njit(cache=True)
def _counters(index, realization, step, key, out):
    """The Philox words of counters (index, step, realization) for every realization (rows)
    and index (columns) into out (4, rows, columns); step and key as two 32-bit words."""
    for r in range(realization.size):
        for i in range(index.size):
            words = _philox(index[i], step[0], step[1], realization[r], key[0], key[1], 10)
            out[0, r, i], out[1, r, i], out[2, r, i], out[3, r, i] = words


def _philox_words(seed, realization, step, index):
    """The four Philox words of counter (index, step, realization), broadcast together:
    realization and index are scalars or 1D, or a column (realizations, 1) and a row."""
    index = np.asarray(index, dtype=np.uint64)
    realization = np.asarray(realization, dtype=np.uint64)
    shape = np.broadcast_shapes(index.shape, realization.shape)
    if realization.size != 1 and index.size != 1 and realization.shape[-1] != 1:
        raise ValueError("philox words: realizations along the rows, indices along the columns")
    out = np.empty((4, realization.size, index.size), dtype=np.uint32)
    words = np.array([step & 0xFFFFFFFF, (step >> 32) & 0xFFFFFFFF, seed & 0xFFFFFFFF,
                      (seed >> 32) & 0xFFFFFFFF], dtype=np.uint64)
    _counters(index.ravel() & _MASK, realization.ravel(), words[:2], words[2:], out)
    return out.reshape((4,) + shape)


def standard_normals(seed, realization, step, index, pair=True):
    """Two independent N(0, 1) arrays for each node index (Box-Muller on Philox output);
    the first only, unless pair."""
    r = _philox_words(seed, realization, step, index)
    u1 = (r[0].astype(np.float64) + 0.5) / 2.0 ** 32
    u2 = (r[1].astype(np.float64) + 0.5) / 2.0 ** 32
    radius = np.sqrt(-2.0 * np.log(u1))
    if not pair:
        return radius * np.cos(2 * np.pi * u2)
    return radius * np.cos(2 * np.pi * u2), radius * np.sin(2 * np.pi * u2)


def stream_key(interval, level=0, position=0):
    """The counter word of sub-interval `position` (of 2^level) of noise interval
    `interval`: interval n draws stream n + 1; level 0 is the stream of FaceNoise."""
    return (interval + 1) | (((level << 24) | position) << 32)


def face_normals(seed, realizations, interval, level, position, lower, component, path=None):
    """Standard normals of the Brownian path on each face for each member: the increment
    over sub-interval `position` of level `level` of interval `interval`, over sqrt of its
    length.

    The increment of the whole interval is Z(interval, 0, 0); a sub-interval of length d
    splits by the Brownian bridge into d/2 halves W/2 +- (sqrt(d)/2) z with z keyed by
    (interval, level + 1, its position), so the path is one function of (seed,
    realization, time) at any level, and a step of dt is the sum of its two dt/2 halves.
    A face takes normal `component` (0: x, 1: y) of the counter of its lower node.
    `path`, a dict kept by the caller, holds the last increment of every level, which the
    following sub-intervals share (2 draws a step on average instead of level + 1), and the
    last draw of every level, which two sibling sub-intervals share. Each node's pair of
    normals is drawn once for its two faces.
    """
    members = np.asarray(realizations)[:, None]
    path = {} if path is None else path
    who = (seed, members.tobytes(), lower.tobytes(), interval)
    if path.get("faces", (None,))[0] != who[2]:
        path["faces"] = (who[2],) + np.unique(lower, return_inverse=True)
    nodes, face_node = path["faces"][1:]

    def draw(lev, pos):
        key = who + (pos,)
        if path.get(("draw", lev), (None,))[0] != key:
            stream = stream_key(interval, lev, pos)
            if not component.any():
                z = standard_normals(seed, members, stream, nodes[None, :], pair=False)
                value = z[:, face_node]
            else:
                z = standard_normals(seed, members, stream, nodes[None, :])
                value = np.where(component[None, :] == 0, z[0][:, face_node],
                                 z[1][:, face_node])
            path[("draw", lev)] = (key, value)
        return path[("draw", lev)][1]

    def increment(lev, pos):  # over sub-interval pos of level lev, in units of sqrt(1)
        key = who + (pos,)
        if path.get(lev, (None,))[0] != key:
            if lev == 0:
                value = draw(0, 0)
            else:
                sign = 1.0 - 2.0 * (pos & 1)
                value = 0.5 * increment(lev - 1, pos >> 1) + \
                    sign * 0.5 * 2.0 ** (-(lev - 1) / 2) * draw(lev, pos >> 1)
            path[lev] = (key, value)
        return path[lev][1]

    return increment(level, position) * 2.0 ** (level / 2)


def auxiliary_normals(seed, realizations, interval, level, position, count):
    """`count` standard normals per member for a sub-interval, from a stream apart from the
    path's (bit 63 of the counter word set): the O(dt) part of the Metropolis proposal."""
    key = stream_key(interval, level, position) | (1 << 63)
    return standard_normals(seed, np.asarray(realizations)[:, None], key,
                            np.arange(count)[None, :])[0]


def uniforms(seed, realizations, interval, level=0, position=0):
    """One uniform in (0, 1) per member for the sub-interval (the Metropolis test): word 2
    of counter 0, which no normal uses."""
    r = _philox_words(seed, np.asarray(realizations), stream_key(interval, level, position), 0)
    return (r[2].astype(np.float64) + 0.5) / 2.0 ** 32


def block_draws(seed, realizations, interval, level, position, blocks, size):
    """The Metropolis uniforms of a step's `blocks` block moves per member (word 2 of
    counters 0 .. blocks - 1: block 0's is `uniforms`), and the offset of its first block
    in [0, size) (word 3 of counter 0). The normals take words 0 and 1 only."""
    r = _philox_words(seed, np.asarray(realizations)[:, None],
                      stream_key(interval, level, position), np.arange(blocks)[None, :])
    return (r[2].astype(np.float64) + 0.5) / 2.0 ** 32, (r[3][:, 0] % size).astype(np.int64)


class FaceNoise:
    """Face noise of a `Blister`: xi per face, the limited increment, intervention counts."""

    def __init__(self, problem, N, seed, floor):
        self.problem = problem
        self.grid = grid = problem.grid
        self.N, self.seed, self.floor = N, seed, floor
        self.realization = 0
        self.limited_faces = 0  # faces whose noise flux the positivity limiter scaled
        self.frozen_interval = None  # interval whose face fluxes the implicit scheme holds
        self.frozen = None  # (ghosted h at its start, face fluxes per axis as dh/dt)
        self.work = grid.da.createGlobalVec()
        self.work_local = grid.da.createLocalVec()
        self.comm = grid.da.comm.tompi4py()
        # Global node index of every ghosted node (padding included), wrapped when periodic,
        # and whether it lies off the pinned boundary.
        idx, interior = [], []
        for (s, e), n in zip(reversed(grid.ranges), reversed(grid.sizes)):
            i = np.arange(s - 1, e + 1)
            idx.append(i % n if grid.periodic else np.clip(i, 0, n - 1))
            interior.append(np.ones(i.size, bool) if grid.periodic else (i > 0) & (i < n - 1))
        if grid.dim == 1:
            self.node_index = idx[0]
        else:
            self.node_index = idx[0][:, None] * grid.sizes[0] + idx[1][None, :]
        # Faces open to noise (both nodes off the pinned boundary), in the face layout.
        inside = interior[0] if grid.dim == 1 else interior[0][:, None] & interior[1][None, :]
        self.open_faces = []
        self._owned_faces = []  # each face counted once: the rank owning its upper node
        for axis in range(grid.dim):
            lo, hi = _pair(inside, axis, grid.dim)
            self.open_faces.append((lo & hi).astype(float))
            own = [slice(None)] * grid.dim
            own[axis] = slice(1, None)
            self._owned_faces.append(tuple(own))

    def normals(self, step):
        """xi on the faces of each axis, in the face layout of model._pair (axis order y, x)."""
        z = standard_normals(self.seed, self.realization, step, self.node_index)
        dim = self.grid.dim
        out = []
        for axis in range(dim):
            component = z[0] if axis == dim - 1 else z[1]  # x faces take normal 0
            lo, _ = _pair(component, axis, dim)  # a face belongs to its lower node
            out.append(lo.copy())
        return out

    def face_fluxes(self, h, step):
        """sqrt(m_f) xi_f per axis on the ghosted height h; zero on faces that touch the
        pinned boundary (closed, or between boundary nodes, which never change)."""
        m = self.problem.face_mobility
        fluxes = []
        for axis, xi in enumerate(self.normals(step)):
            lo, hi = _pair(h, axis, h.ndim)
            fluxes.append(np.sqrt(np.maximum(m(lo, hi), 0.0)) * xi * self.open_faces[axis])
        return fluxes

    def scales(self, dt):
        """Height moved per unit face flux along each numpy axis: N sqrt(dt/dV)/dx."""
        s = self.grid.spacing
        dim = self.grid.dim
        return [self.N * np.sqrt(dt / self.grid.dV) / s[dim - 1 - axis] for axis in range(dim)]

    def limit(self, h_ghost, fluxes, dt):
        """Scale face fluxes so that no node loses more than (1 - floor) of its height.

        Face k lies between owned nodes k - 1 and k; a positive flux moves mass from the
        upper node to the lower one. Returns the new fluxes and the number of faces scaled.
        """
        dim = self.grid.dim
        core = (slice(1, -1),) * dim
        outgoing = np.zeros(h_ghost[core].shape)
        for axis, (q, c) in enumerate(zip(fluxes, self.scales(dt))):
            lower = [slice(None)] * dim
            upper = [slice(None)] * dim
            lower[axis], upper[axis] = slice(0, -1), slice(1, None)
            outgoing += np.maximum(c * q, 0.0)[tuple(lower)] + np.maximum(-c * q, 0.0)[tuple(upper)]
        allowed = (1.0 - self.floor) * h_ghost[core]
        factor = np.ones_like(outgoing)
        over = outgoing > allowed
        factor[over] = allowed[over] / outgoing[over]
        ghost_factor = self._store_factor(factor)  # collective: every rank calls it
        limited = 0
        new = []
        for axis, q in enumerate(fluxes):
            f_lo, f_hi = _pair(ghost_factor, axis, dim)
            donor = np.where(q > 0, f_hi, f_lo)
            limited += int(np.count_nonzero(donor[self._owned_faces[axis]] < 1.0))
            new.append(q * donor)
        return new, limited

    def _store_factor(self, factor):
        """Share the owned limiter factors with the neighbours; ghosted array back."""
        w = self.grid.owned(self.work, readonly=False)
        w[..., H] = factor
        return self.grid.ghosted(self.work, self.work_local)[..., H]

    def divergence(self, fluxes):
        """D(q) on the owned nodes, zero on the pinned boundary nodes (before the scales)."""
        out = divergence(fluxes, self.grid.spacing)
        out[self.problem.boundary] = 0.0
        return out

    def _limited_fluxes(self, U, index, dt):
        """Ghosted h of U and its limited face fluxes sqrt(m_f) xi_f for stream `index`."""
        low = self.lowest(self.grid.owned(U)[..., H])
        if low <= 0.0:
            raise PositivityError(f"h <= 0 ({low:.3e}) at the start of noise "
                                  f"interval {index - 1}")
        h = self.grid.ghosted(U, self.problem.local)[..., H].copy()
        fluxes, limited = self.limit(h, self.face_fluxes(h, index), dt)
        self.limited_faces += limited
        return h, fluxes

    def lowest(self, owned):
        """The smallest h over every rank, so that every rank stops alike (collective)."""
        return self.comm.allreduce(float(owned.min()) if owned.size else np.inf, op=MPI.MIN)

    def freeze(self, U, index, dt):
        """Freeze the limited face fluxes of an interval (implicit scheme); see `source`."""
        h, fluxes = self._limited_fluxes(U, index, dt)
        rate = self.N / np.sqrt(dt * self.grid.dV)
        self.frozen = (h, [rate * q for q in fluxes])

    def source(self, gu):
        """dh/dt of the frozen interval at the ghosted state gu.

        A face's flux fades with its donor's height once the donor has drained below
        `floor` times its height at the interval's start: a node that the deterministic
        flow empties inside the interval cannot be driven below zero by its noise. The face
        flux stays one number for both of its nodes, so mass is still exactly conserved.
        """
        h0, fluxes = self.frozen
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.clip(np.where(h0 > 0, gu[..., H] / (self.floor * h0), 1.0), 0.0, 1.0)
        scaled = []
        for axis, q in enumerate(fluxes):
            r_lo, r_hi = _pair(r, axis, self.grid.dim)
            scaled.append(q * np.where(q > 0, r_hi, r_lo))
        return self.divergence(scaled)

    def increment(self, U, index, dt):
        """dh over an interval of length dt from the state U (Ito; explicit scheme)."""
        _, fluxes = self._limited_fluxes(U, index, dt)
        return self.N * np.sqrt(dt / self.grid.dV) * self.divergence(fluxes)


class MidpointNoise(FaceNoise):
    """The noise of -blister_noise_scheme ts_midpoint, evaluated inside the implicit step.

    TSTHETA with theta = 1/2 and the midpoint form (-ts_theta_endpoint false) solves for the
    stage X = (h + y)/2 with Xdot = (y - h)/dt; the residual takes, at X,

        N sqrt(1/(dt dV)) D( sqrt(m_f(X)) xi_f )   and half the Ito drift

    (the Stratonovich form of the Gibbs-consistent SDE: the midpoint mobility supplies the
    other half; the move of the midpoint scheme without its accept/reject). xi_f are the
    normals of the Brownian path over the step [t, t + dt] (face_normals): the step is
    sub-interval `position` of level `level` of noise interval n of -blister_noise_dt, so a
    step that TS halves after a failed Newton solve, or a stage with h <= 0 at its midpoint
    or end point (the residual is NaN there), is redone as two half steps of the same path
    (the Brownian bridge), down to -blister_noise_depth levels below -blister_dt.
    """

    def __init__(self, problem, params):
        super().__init__(problem, params["N"], params["seed"], params["noise_floor"])
        self.base, self.level0 = params["noise_dt"] or params["dt"], noise_level(params)
        self.depth = params["noise_depth"]
        dim = self.grid.dim
        self.lower, self.component, self.shapes = [], [], []
        for axis in range(dim):
            lo, _ = _pair(self.node_index, axis, dim)
            self.lower.append(np.ascontiguousarray(lo).ravel().astype(np.int64))
            self.component.append(np.full(lo.size, 0 if axis == dim - 1 else 1))
            self.shapes.append(lo.shape)
        self.key, self.xi, self.rate = None, None, 0.0
        self.paths = [{} for _ in range(dim)]  # the bridge's shared ancestors, per axis

    def sub_interval(self, t, dt):
        """(interval, level, position) of the step [t, t + dt] in the Brownian tree."""
        n = interval(t, self.base)
        level = int(round(np.log2(self.base / dt)))
        position = int(round((t - n * self.base) / dt))
        if abs(self.base / 2 ** level - dt) > 1e-9 * dt or \
                abs(n * self.base + position * dt - t) > 1e-6 * dt:
            raise RuntimeError(f"ts_midpoint: the step [{t:.17g}, +{dt:.17g}] is not a "
                               "dyadic sub-interval of -blister_noise_dt")
        return n, level, position

    def stage(self, ts):
        """Ready xi and the rate for the step TS is solving (called by the residual)."""
        t, dt = ts.getTime(), ts.getTimeStep()
        n, level, position = self.sub_interval(t, dt)
        key = (self.realization, n, level, position)
        if key == self.key:
            return
        if level - self.level0 > self.depth:
            raise PositivityError(f"ts_midpoint: the step at t={t:.6e} was refined "
                                  f"{level - self.level0} times (-blister_noise_depth "
                                  f"{self.depth}) and still failed")
        members = np.array([self.realization])
        # The batched schemes' face move is the mass carried from a face's lower node to its
        # upper one; D(sqrt(m) xi), the equation's div(h^(3/2) eta), carries it the other
        # way, so xi is minus the path's normals: both then run one Brownian path.
        self.xi = [-face_normals(self.seed, members, n, level, position, lower, comp,
                                 path)[0].reshape(shape) * open_
                   for lower, comp, shape, open_, path in
                   zip(self.lower, self.component, self.shapes, self.open_faces, self.paths)]
        self.rate, self.key = self.N / np.sqrt(dt * self.grid.dV), key

    def source(self, gu):
        """N sqrt(1/(dt dV)) D(sqrt(m_f) xi_f) at the ghosted stage state gu."""
        m = self.problem.face_mobility
        h = gu[..., H]
        fluxes = []
        for axis, xi in enumerate(self.xi):
            lo, hi = _pair(h, axis, h.ndim)
            fluxes.append(self.rate * np.sqrt(np.maximum(m(lo, hi), 0.0)) * xi)
        return self.divergence(fluxes)


DEPTH_MAX = 30  # levels of refinement below -blister_dt that dyadic_step resolves


def noise_level(params):
    """Level of -blister_dt in the Brownian tree of -blister_noise_dt: dt = noise_dt/2^level."""
    base = params["noise_dt"] or params["dt"]
    level = int(round(np.log2(base / params["dt"])))
    if level < 0 or abs(base / 2 ** level - params["dt"]) > 1e-9 * params["dt"]:
        raise InputError(f"-blister_dt: {params['dt']:g} must be -blister_noise_dt "
                         f"({base:g}) over a power of 2")
    return level


def dyadic_step(t, dt):
    """The step after a refined one: the longest dt/2^j of which t's offset in its interval
    of dt is a multiple, so that the step is a node of the Brownian tree (dt at a boundary)."""
    offset = t / dt - np.floor(t / dt + 1e-9)
    if offset < 1e-9 or offset > 1 - 1e-9:
        return next_step(t, dt)
    k = int(round(offset * 2 ** DEPTH_MAX))  # t carries the round-off of its steps
    j = DEPTH_MAX - ((k & -k).bit_length() - 1)
    return dt / 2 ** j


class PositivityError(Exception):
    """h reached zero or below: the run cannot go on."""


def make_noise(problem, params):
    """Factory: the noise of `-blister_noise_scheme` for `problem`.

    Returns (noise, pre_step, post_step): the FaceNoise (its data: seed, realization,
    intervention count) and the hooks to run before and after each step (None if unused).

    Noise lives on the fixed intervals [n dt, (n + 1) dt) of dt = -blister_dt: interval n
    draws stream index n + 1. When Newton fails, TS may subdivide an interval; the noise of
    the interval is the same whatever the subdivision, so the realization does not depend
    on the solver (nor on the rank count, nor on a restart).

    implicit: on entering an interval, the pre-step freezes the (limited) face fluxes
      sqrt(m_f) xi_f at the state there; every step inside takes the source
      N D(...)/sqrt(dV dt), so that the interval receives N sqrt(dt/dV) D(...) in all
      (less where a donor node drains inside the interval: `FaceNoise.source`).
    explicit: at the end of an interval, the post-step adds dh (from the state the step
      produced) and rebuilds psi and p, so the algebraic rows hold again.
    """
    grid = problem.grid
    dt = params["dt"]
    noise = FaceNoise(problem, params["N"], params["seed"], params["noise_floor"])

    def post_step(ts):
        t = ts.getTime()
        n = round(t / dt)
        if abs(t / dt - n) > 1e-6:
            return  # inside an interval that TS subdivided
        dh = noise.increment(ts.getSolution(), n, dt)
        U = ts.getSolution()
        u = grid.owned(U, readonly=False)
        u[..., H] += dh
        if noise.lowest(u[..., H]) <= 0.0:
            raise PositivityError(f"h <= 0 after the noise increment at t={t:.6e}")
        problem.make_consistent(U)

    def pre_step(ts):
        n = interval(ts.getTime(), dt)
        if noise.frozen_interval != n:
            noise.frozen_interval = n
            noise.freeze(ts.getSolution(), n + 1, dt)
            problem.noise_source = noise.source

    if params["noise_scheme"] == "ts_midpoint":
        noise = MidpointNoise(problem, params)

        def set_source(ts):
            problem.noise_source, problem.stage = noise.source, noise.stage

        def consistent(ts):  # psi and p of y = 2 X - h; exact but for a nonlinear adhesion
            problem.make_consistent(ts.getSolution())

        return noise, set_source, consistent if any(problem.adhesion[:2]) else None
    if params["noise_scheme"] == "explicit":
        return noise, None, post_step
    return noise, pre_step, None


def interval(t, dt):
    """Index of the noise interval [n dt, (n + 1) dt) that holds t."""
    return int(np.floor(t / dt + 1e-6))


def next_step(t, dt):
    """The step that ends at the next interval boundary (at most dt)."""
    return (interval(t, dt) + 1) * dt - t
