"""Diagnostics of the blister, one implementation for every stepper.

`Diagnostics` works on heights shaped (members, [ny,] nx) in natural order (x fastest): a
batched stepper hands it its batch, a TS run gathers its one member to rank 0 first
(run.Run), so the numbers do not depend on the rank count or the stepper.

The blister region (physics notes: the domain moment of (h - eps)_+ counts the rough
precursor film, weighted by x^2, and so measures the box):

- the pieces are the connected sets of nodes with h > c eps (c = -blister_contour;
  neighbours along the axes, 4-connected in 2D; across the wrap on periodic grids);
- the region is the piece that holds the maximum of h, together with every other piece
  whose excess volume int (h - eps)_+ is at least f = -blister_fragment_fraction of that
  piece's. A neck of the blister that dips below c eps splits it into pieces of comparable
  volume, which stay in the region, so R and the front change only by the neck's nodes;
  film spikes above c eps hold a small fraction of the volume and stay out.

Per member, with b = (h - eps)_+ and trapezoidal weights w:

- mass = int h dx, H = max h;
- X, R: centre and second-moment radius of b over the region, in coordinates relative to
  the maximum (minimum image when periodic), R^2 = int |x - X|^2 b / int b;
- R_domain: the same moment over the whole domain (the quantity R was before);
- R_excess: the second-moment radius of the signed excess h - eps over the whole domain,
  about its centre (minimum image relative to the maximum when periodic). Free of any
  contour, and linear in h but for the centre: the film's fluctuations enter with their
  sign, so they average out of an ensemble and fluid that drains into the film still
  counts. Its denominator is the conserved excess volume;
- front: 1D, half the distance between the region's outer c eps crossings (linearly
  interpolated between nodes); 2D, the radius sqrt(area/pi) of the disc of the region's
  area (its nodes' weights);
- wall_gap: the smallest distance from a node of the region to the boundary (inf when
  periodic);
- film_rms: the rms of h - eps over the nodes outside the region (weighted by w);
- pieces: how many pieces the region has (1 unless the blister split).

For the self-similar profiles R is the front position divided by sqrt(7) (1D) or 2 (2D).
"""

import sys

import numpy as np
from scipy import ndimage

NAMES = ("mass", "H", "R", "X", "R_domain", "R_excess", "front", "wall_gap", "film_rms",
         "pieces")


class Diagnostics:
    """Per-member diagnostics of a uniform grid with `sizes` (nx[, ny]) nodes on [-L, L]^d."""

    def __init__(self, sizes, spacing, L, periodic, eps, c=3.0, fraction=0.1):
        self.sizes, self.spacing, self.L = tuple(sizes), tuple(spacing), L
        self.periodic, self.eps, self.threshold, self.fraction = periodic, eps, c * eps, fraction
        self.dim = len(sizes)
        self.nodes = int(np.prod(sizes))
        shape = tuple(reversed(self.sizes))  # numpy order: y first
        w = np.full(shape, float(np.prod(spacing)))
        if not periodic:
            for axis in range(self.dim):
                edge = [slice(None)] * self.dim
                for k in (0, -1):
                    edge[axis] = k
                    w[tuple(edge)] *= 0.5
        self.weights = w
        # coordinates per numpy axis, and the distance of each node to the nearest wall
        self.axes = [-L + dx * np.arange(n)
                     for n, dx in zip(reversed(self.sizes), reversed(self.spacing))]
        self.mesh = np.meshgrid(*self.axes, indexing="ij")
        self.to_wall = (np.full(shape, np.inf) if periodic else
                        np.min([L - np.abs(c) for c in self.mesh], axis=0))
        structure = np.zeros((3,) * (self.dim + 1), bool)  # no links between members
        centre = (1,) * (self.dim + 1)
        structure[centre] = True
        for axis in range(1, self.dim + 1):
            for k in (0, 2):
                idx = list(centre)
                idx[axis] = k
                structure[tuple(idx)] = True
        self.structure = structure

    @classmethod
    def of(cls, grid, params):
        """The diagnostics of a `Grid` with the run's -blister_ parameters."""
        return cls(grid.sizes, grid.spacing, grid.L, grid.periodic, params["eps"],
                   params["contour"], params["fragment_fraction"])

    # ----- the region -----
    def pieces(self, h):
        """Labels of the pieces (0 outside every piece), unique over members."""
        labels, count = ndimage.label(h > self.threshold, structure=self.structure)
        if self.periodic and count:
            labels = self._join_across_wrap(labels, count)
        return labels

    def _join_across_wrap(self, labels, count):
        """Merge the pieces that touch across the periodic wrap (each axis)."""
        pairs = []
        for axis in range(1, self.dim + 1):
            first, last = np.take(labels, 0, axis=axis), np.take(labels, -1, axis=axis)
            both = (first > 0) & (last > 0)
            pairs.append(np.stack([first[both], last[both]]))
        a, b = np.concatenate(pairs, axis=1)
        root = np.arange(count + 1)
        while True:  # propagate the smaller root over each pair until nothing changes
            low = np.minimum(root[a], root[b])
            new = root.copy()
            np.minimum.at(new, a, low)
            np.minimum.at(new, b, low)
            new = new[new]
            if np.array_equal(new, root):
                return root[labels]
            root = new

    def region(self, h, excess, top):
        """Boolean mask of the blister region of each member, and its number of pieces;
        `excess` is (h - eps)_+ times the weights, `top` the flat index of each maximum."""
        members = h.shape[0]
        labels = self.pieces(h)
        flat = labels.reshape(members, self.nodes)
        count = int(flat.max())
        volume = np.bincount(flat.ravel(), weights=excess.ravel(), minlength=count + 1)
        peak = flat[np.arange(members), top]  # the piece of each maximum (0: none)
        owner = np.zeros(count + 1, dtype=int)  # the member of each piece
        owner[flat] = np.arange(members)[:, None]
        keep = volume >= self.fraction * volume[peak][owner]
        keep[peak] = True
        keep[0] = False
        return keep[labels], np.bincount(owner[keep], minlength=members)

    # ----- the diagnostics -----
    def __call__(self, h):
        """{name: array over members} of heights h shaped (members, [ny,] nx)."""
        h = np.asarray(h, dtype=float)
        members, d = h.shape[0], self.dim
        space = tuple(range(1, d + 1))
        if not members:  # a rank with no member in this round
            return {name: np.zeros((0, 2) if name == "X" and d == 2 else 0) for name in NAMES}
        w, eps = self.weights, self.eps
        b = np.maximum(h - eps, 0.0) * w
        top = h.reshape(members, self.nodes).argmax(axis=1)
        mask, pieces = self.region(h, b, top)
        out = {"mass": np.sum(h * w, axis=space), "H": h.max(axis=space), "pieces": pieces}
        # whole domain, in box coordinates (the former R)
        vol = b.sum(axis=space)
        with np.errstate(invalid="ignore", divide="ignore"):
            r2 = sum(np.sum(b * x * x, axis=space) / vol - (np.sum(b * x, axis=space) / vol) ** 2
                     for x in self.mesh)
        out["R_domain"] = np.sqrt(np.maximum(r2, 0.0))
        # the region, and the signed excess, in coordinates relative to the maximum
        peak = np.unravel_index(top, h.shape[1:])
        centre, r2 = self._moment(np.where(mask, b, 0.0), peak)
        out["R"] = np.sqrt(np.maximum(r2, 0.0))
        out["X"] = centre[0] if d == 1 else np.stack(centre, axis=1)
        out["R_excess"] = np.sqrt(np.maximum(self._moment((h - eps) * w, peak)[1], 0.0))
        out["front"] = self._front(h, mask)
        gap = np.where(mask, self.to_wall, np.inf).min(axis=space)
        out["wall_gap"] = np.where(mask.any(axis=space), gap, np.nan)
        outside = ~mask
        wo = np.where(outside, w, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            out["film_rms"] = np.sqrt(np.sum(wo * (h - eps) ** 2, axis=space) /
                                      wo.sum(axis=space))
        return out

    def _moment(self, b, peak):
        """Centre (x[, y]) and squared second-moment radius of the weights b of each member,
        in coordinates relative to the node `peak` (minimum image when periodic)."""
        d = self.dim
        space = tuple(range(1, d + 1))
        vol = b.sum(axis=space)
        centre, r2 = [], 0.0
        for k, coord in enumerate(self.axes):
            x0 = coord[peak[k]].reshape((-1,) + (1,) * d)
            shape = [1] * (d + 1)
            shape[k + 1] = -1
            rel = coord.reshape(shape) - x0
            if self.periodic:
                rel = (rel + self.L) % (2 * self.L) - self.L
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = np.sum(b * rel, axis=space) / vol
                r2 = r2 + np.sum(b * rel * rel, axis=space) / vol - mean ** 2
            c = x0.ravel() + mean
            if self.periodic:
                c = (c + self.L) % (2 * self.L) - self.L
            centre.append(c)
        return centre[::-1], r2  # (x, y)

    def _front(self, h, mask):
        """1D: half the distance between the outer threshold crossings; 2D: sqrt(area/pi)."""
        if self.dim == 2:
            return np.sqrt(np.where(mask, self.weights, 0.0).sum(axis=(1, 2)) / np.pi)
        members, n = h.shape
        dx, c = self.spacing[0], self.threshold
        if self.periodic:  # the region's extent: its nodes, each a cell of dx
            return 0.5 * dx * mask.sum(axis=1)
        any_ = mask.any(axis=1)
        left = np.where(any_, mask.argmax(axis=1), 0)
        right = np.where(any_, n - 1 - mask[:, ::-1].argmax(axis=1), 0)
        rows = np.arange(members)
        x = self.axes[0]

        def crossing(inside, outside):
            """Where h = c between an inside node and its outside neighbour (the inside
            node itself at the wall)."""
            o = np.clip(outside, 0, n - 1)
            hi, ho = h[rows, inside], h[rows, o]
            frac = np.clip((hi - c) / np.where(hi > ho, hi - ho, np.inf), 0.0, 1.0)
            at = x[inside] + frac * (x[o] - x[inside])
            return np.where(outside == o, at, x[inside])

        width = crossing(right, right + 1) - crossing(left, left - 1)
        return np.where(any_, 0.5 * width, 0.0)


class WallWatch:
    """Says once, in one line, when the blister region of a realization first comes within
    -blister_wall_gap of the boundary; with -blister_wall_action fail it raises `error`
    instead. Called with the same numbers on every rank, so every rank acts alike."""

    def __init__(self, params, error, comm=None):
        self.gap, self.error = watched_gap(params), error
        self.fail = params["wall_action"] == "fail"
        self.quiet = comm is not None and comm.rank != 0  # a warning, not a progress line
        self.said = False

    def __call__(self, t, realizations, gaps):
        gaps = np.asarray(gaps, dtype=float)
        close = np.flatnonzero(gaps < self.gap)
        if self.said or not self.gap or not close.size:
            return
        k = close[np.argmin(gaps[close])]
        text = wall_message(t, realizations[k], gaps[k], self.gap)
        if self.fail:
            raise self.error(f"{text} (-blister_wall_action fail)")
        self.said = True
        if not self.quiet:
            print(f"tsblister: warning: {text}", file=sys.stderr, flush=True)


def watched_gap(params):
    """-blister_wall_gap, or 0 (not watched) for a flat film, which has no blister."""
    return 0.0 if params["ic"] == "flat" else params["wall_gap"]


def wall_message(t, realization, gap, limit):
    return (f"the blister region of realization {int(realization)} came within {gap:.4g} of "
            f"the boundary at t={t:.4e} (-blister_wall_gap {limit:g}): the box is too small "
            f"to measure the blister beyond this time")
