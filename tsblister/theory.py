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


def second_moment_factor(dim):
    """R (second moment) / R_front for the self-similar profile."""
    return 1 / math.sqrt(7) if dim == 1 else 0.5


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
