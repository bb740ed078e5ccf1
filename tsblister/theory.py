"""Theory the simulations are checked against: spreading laws and power-law fits.

Spreading exponents (physics notes; the paper's text and captions disagree on H):
deterministic R ~ t^(2/17), H ~ t^(-2/17) in 1D and R ~ t^(1/11), H ~ t^(-2/11) in 2D;
stochastic R ~ t^(1/4) (1D) and t^(1/6) (2D).

Deterministic prefactor (derived in the notes from the peeling law
dR/dt = eps^(1/2) (kappa/1.35)^(5/2) with kappa = 7.5 A/R^3 in 1D and 24 V/(pi R^4) in 2D):
R_front^(17/2) = (17/2) eps^(1/2) (7.5 A/1.35)^(5/2) t in 1D and
R_front^11 = 11 eps^(1/2) (24 V/(1.35 pi))^(5/2) t in 2D. The second-moment radius of the
self-similar profile is R_front/sqrt(7) (1D) or R_front/2 (2D).
"""

import math

import numpy as np

EXPONENTS = {
    # (dim, regime): (R exponent, H exponent)
    (1, "deterministic"): (2 / 17, -2 / 17),
    (2, "deterministic"): (1 / 11, -2 / 11),
    (1, "stochastic"): (1 / 4, -1 / 4),
    (2, "stochastic"): (1 / 6, -1 / 3),
}

# Blister content above the film of h = eps + 1 - tanh(50 |x|^2)
AREA_1D = 0.214431  # int (1 - tanh(50 x^2)) dx over the line
VOLUME_2D = math.pi * math.log(2) / 50  # int (1 - tanh(50 r^2)) dA over the plane


def front_radius(t, dim, eps, content=None):
    """Deterministic front position from the peeling law (no initial-radius offset)."""
    t = np.asarray(t, dtype=float)
    if dim == 1:
        a = AREA_1D if content is None else content
        return (8.5 * math.sqrt(eps) * (7.5 * a / 1.35) ** 2.5 * t) ** (2 / 17)
    v = VOLUME_2D if content is None else content
    return (11 * math.sqrt(eps) * (24 * v / (1.35 * math.pi)) ** 2.5 * t) ** (1 / 11)


def fit_power_law(t, y, t_min=None, t_max=None):
    """Least-squares exponent of y ~ t^b over [t_min, t_max]: (b, standard error)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    keep = np.isfinite(y) & (t > 0) & (y > 0)
    if t_min is not None:
        keep &= t >= t_min
    if t_max is not None:
        keep &= t <= t_max
    x, z = np.log(t[keep]), np.log(y[keep])
    if x.size < 3:
        raise ValueError("fewer than 3 points in the fit window")
    A = np.vstack([x, np.ones_like(x)]).T
    coef, res, *_ = np.linalg.lstsq(A, z, rcond=None)
    dof = x.size - 2
    s2 = float(np.sum((z - A @ coef) ** 2)) / max(dof, 1)
    cov = s2 * np.linalg.inv(A.T @ A)
    return float(coef[0]), float(math.sqrt(cov[0, 0]))


def ensemble_exponent(t, Y, t_min=None, t_max=None):
    """Exponent of the ensemble mean of Y [realizations, times] ~ t^b over [t_min, t_max],
    with its standard error by the jackknife over the independent realizations (the
    least-squares error of the mean curve's fit says nothing of the ensemble's noise)."""
    Y = np.asarray(Y, float)
    b, _ = fit_power_law(t, Y.mean(axis=0), t_min, t_max)
    m = len(Y)
    if m < 2:
        raise ValueError("the jackknife needs at least 2 realizations")
    leave = np.array([fit_power_law(t, (Y.sum(axis=0) - Y[i]) / (m - 1), t_min, t_max)[0]
                      for i in range(m)])
    return b, float(np.sqrt((m - 1) / m * np.sum((leave - leave.mean()) ** 2)))


def discrete_laplacian_symbol(k, spacing):
    """lambda(k) = sum_j (4/dx_j^2) sin^2(k_j dx_j/2): the compact Laplacian's -symbol."""
    return sum(4.0 / dx ** 2 * np.sin(kj * dx / 2) ** 2 for kj, dx in zip(k, spacing))


def structure_function(lam, h0, N, dt, steps, theta, scheme, S0=0.0):
    """S(k, t_n) of the linearised discrete scheme about a flat film h0, after n steps.

    Mode amplitude per step: u <- g u + c sigma xi with a = h0^3 lambda^3,
    g = (1 - (1 - theta) a dt)/(1 + theta a dt), sigma^2 = N^2 h0^3 lambda dt, and
    c = 1/(1 + theta a dt) when the frozen increment enters the implicit step ("implicit"),
    c = 1 when it is added after the step and sampled after it ("explicit"). Hence
    S_n = g^(2n) S0 + c^2 sigma^2 (1 - g^(2n))/(1 - g^2); for theta = 1/2 and "implicit"
    the stationary value is N^2/(2 lambda^2) exactly, at any dt (physics notes).
    """
    lam = np.asarray(lam, dtype=float)
    a = h0 ** 3 * lam ** 3
    g = (1 - (1 - theta) * a * dt) / (1 + theta * a * dt)
    c = 1 / (1 + theta * a * dt) if scheme == "implicit" else np.ones_like(a)
    sigma2 = N ** 2 * h0 ** 3 * lam * dt
    g2n = g ** (2 * steps)
    moving = lam > 0  # the mean (k = 0) neither relaxes nor feels the conservative noise
    growth = np.divide(1 - g2n, 1 - g ** 2, out=np.zeros_like(a), where=moving)
    return g2n * S0 + c ** 2 * sigma2 * growth


def independent_modes(shape):
    """Mask of the DFT modes of a real field that are not the conjugate of a kept one."""
    index = np.indices(shape).reshape(len(shape), -1).T
    conjugate = (-index) % np.array(shape)
    keep = [tuple(i) <= tuple(j) for i, j in zip(index, conjugate)]
    return np.array(keep).reshape(shape)


def measured_structure_function(fields, spacing):
    """(dV/M) |DFT(h - mean h)|^2 of each field in `fields` ([R, ny,] nx arrays)."""
    fields = np.asarray(fields, dtype=float)
    dim = len(spacing)
    axes = tuple(range(1, 1 + dim))
    dev = fields - fields.mean(axis=axes, keepdims=True)
    M = np.prod(fields.shape[1:])
    return float(np.prod(spacing)) / M * np.abs(np.fft.fftn(dev, axes=axes)) ** 2


def mode_symbols(shape, spacing):
    """lambda(k) of every DFT mode of a periodic grid of numpy shape ([ny,] nx)."""
    ks = np.meshgrid(*[2 * np.pi * np.fft.fftfreq(n, d=dx)
                       for n, dx in zip(shape, reversed(spacing))], indexing="ij")
    return discrete_laplacian_symbol(list(reversed(ks)), spacing)


def gibbs_structure_function(shape, spacing, N):
    """The exact S(k) = N^2/(2 lambda^2) of the Gibbs measure of a periodic film (0 at k = 0)."""
    lam = mode_symbols(shape, spacing)
    return np.divide(N ** 2, 2 * lam ** 2, out=np.zeros_like(lam), where=lam > 0)


def gibbs_samples(shape, spacing, N, h0, count, rng, positive=True):
    """Independent films from the exact Gibbs measure exp(-E/kT) of a periodic grid, at mean
    height h0: the Gaussian of S(k) (white noise filtered in Fourier space), conditioned on
    min h > 0 by rejection when `positive`. Independent of any time integrator.
    Returns (films [count, ny, nx], fraction of Gaussian draws kept)."""
    amplitude = np.sqrt(gibbs_structure_function(shape, spacing, N) / np.prod(spacing))
    axes = tuple(range(1, 1 + len(shape)))
    kept, drawn = [], 0
    while sum(len(k) for k in kept) < count:
        batch = max(count, 64)
        white = rng.standard_normal((batch,) + tuple(shape))
        films = h0 + np.fft.ifftn(np.fft.fftn(white, axes=axes) * amplitude, axes=axes).real
        drawn += batch
        if positive:
            films = films[np.all(films.reshape(batch, -1) > 0, axis=1)]
        kept.append(films)
    films = np.concatenate(kept)[:count]
    return films, sum(len(k) for k in kept) / drawn


QUANTILES = (0.01, 0.1, 0.5)


def gibbs_comparison(films, reference, spacing, bins=6):
    """Stationary statistics of simulated films against exact Gibbs samples.

    films: [realizations, times, ny, nx] (or [R, T, nx]) after burn-in; reference:
    [samples, ...] independent exact films (gibbs_samples). The errors of the simulation
    come from its independent realizations (each realization's time average is one
    sample), those of the reference from its independent samples. Returns, for the
    structure function (mode by mode in 1D, in `bins` bins of lambda in 2D) and for the
    QUANTILES of h (compared as the fraction of simulated h below each reference quantile):
    the simulated and reference values and z = difference / combined standard error.
    """
    films, reference = np.asarray(films, float), np.asarray(reference, float)
    shape = films.shape[2:]
    lam = mode_symbols(shape, spacing)
    keep = independent_modes(shape) & (lam > 0)
    if len(shape) == 1:
        groups = [np.flatnonzero(keep.ravel() & (lam.ravel() == v)) for v in np.unique(lam[keep])]
    else:
        edges = np.quantile(lam[keep], np.linspace(0, 1, bins + 1))
        which = np.clip(np.searchsorted(edges, lam.ravel(), side="right") - 1, 0, bins - 1)
        groups = [np.flatnonzero(keep.ravel() & (which == b)) for b in range(bins)]
    R, T = films.shape[:2]
    sim = measured_structure_function(films.reshape((R * T,) + shape), spacing)
    sim = sim.reshape(R, T, -1).mean(axis=1)
    ref = measured_structure_function(reference, spacing).reshape(len(reference), -1)
    out = {"lambda": np.array([lam.ravel()[g].mean() for g in groups])}
    s_sim = np.array([sim[:, g].mean(axis=1) for g in groups]).T  # [R, groups]
    s_ref = np.array([ref[:, g].mean(axis=1) for g in groups]).T
    out.update(_z(s_sim, s_ref, "S"))
    # Quantiles through the distribution function at the reference's quantiles: a
    # fraction below a fixed level is an unbiased mean, a sample quantile of correlated
    # values is not.
    pooled = reference.reshape(len(reference), -1)
    levels = np.quantile(pooled, QUANTILES)
    out["quantile"] = levels
    below_sim = np.array([(films.reshape(R, -1) < q).mean(axis=1) for q in levels]).T
    below_ref = np.array([(pooled < q).mean(axis=1) for q in levels]).T
    out.update(_z(below_sim, below_ref, "fraction_below"))
    return out


def pinned_gibbs_modes(nodes, dx, N, dim=1):
    """The Gibbs Gaussian of a film pinned to h = 1 on the boundary (psi = 0 there), in 1D
    or on a square of nodes^2 in 2D, on the plane of the interior's mass: E = dV sum
    (lap h)^2/2 over the interior is the quadratic form of L = dV lap_D^2 (lap_D the
    Laplacian of the interior with h - 1 = 0 on the boundary). Returns (modes [interior,
    interior - 1] orthonormal on that plane, in the interior's natural order, and their
    exact variances kT/lambda, in ascending lambda)."""
    n = nodes - 2
    lap = (np.diag(np.full(n, -2.0)) + np.diag(np.ones(n - 1), 1) +
           np.diag(np.ones(n - 1), -1)) / dx ** 2
    if dim == 2:
        lap = np.kron(np.eye(n), lap) + np.kron(lap, np.eye(n))
    L = dx ** dim * lap @ lap
    m = n ** dim
    q, _ = np.linalg.qr(np.hstack([np.ones((m, 1)), np.eye(m)[:, :-1]]))
    plane = q[:, 1:]
    lam, V = np.linalg.eigh(plane.T @ L @ plane)
    return plane @ V, 0.5 * N ** 2 / lam


def pinned_gibbs_samples(nodes, dx, N, count, rng, dim=1):
    """Independent interior films [count, interior nodes] of the pinned Gibbs measure at
    mean height 1, conditioned on min h > 0 by rejection; (films, fraction kept)."""
    modes, var = pinned_gibbs_modes(nodes, dx, N, dim)
    kept, drawn = [], 0
    while sum(len(k) for k in kept) < count:
        films = 1.0 + (rng.standard_normal((max(count, 64), len(var))) * np.sqrt(var)) @ modes.T
        drawn += len(films)
        kept.append(films[np.all(films > 0, axis=1)])
    return np.concatenate(kept)[:count], sum(len(k) for k in kept) / drawn


def pinned_gibbs_comparison(films, reference, modes, bins=None):
    """As gibbs_comparison for a pinned film: films [realizations, times, interior], the
    variance of each mode of pinned_gibbs_modes (or their mean over `bins` groups of modes
    of neighbouring eigenvalues, for 2D) and the fraction of h below the reference's
    QUANTILES, each against the exact reference samples."""
    films, reference = np.asarray(films, float), np.asarray(reference, float)
    R = films.shape[0]
    sim = np.mean(((films - 1.0) @ modes) ** 2, axis=1)
    ref = ((reference - 1.0) @ modes) ** 2
    if bins:
        groups = np.array_split(np.arange(modes.shape[1]), bins)
        sim = np.stack([sim[:, g].mean(axis=1) for g in groups], axis=1)
        ref = np.stack([ref[:, g].mean(axis=1) for g in groups], axis=1)
    out = _z(sim, ref, "S")
    levels = np.quantile(reference, QUANTILES)
    out["quantile"] = levels
    out.update(_z(np.array([(films.reshape(R, -1) < q).mean(axis=1) for q in levels]).T,
                  np.array([(reference < q).mean(axis=1) for q in levels]).T, "fraction_below"))
    return out


def _z(sim, ref, name):
    """Means, their ratio and the z-score of two sets of independent samples (rows)."""
    a, b = sim.mean(axis=0), ref.mean(axis=0)
    se = np.sqrt(sim.var(axis=0, ddof=1) / len(sim) + ref.var(axis=0, ddof=1) / len(ref))
    return {name: a, f"{name}_reference": b, f"{name}_ratio": a / b, f"{name}_z": (a - b) / se}
