"""Regime calculator: from dimensional inputs to N, Gamma, S, tau and the stochastic window.

    python -m tsblister.regimes --B-kT 10 --L 1e-6 --h0 5e-8 --hamaker-kT 10 --K 1e7 --dim 2
    python -m tsblister.regimes ... --json

Non-dimensional numbers (paper): N = sqrt(2 kT L^2/(B h0^2)), Gamma = A L^4/(B h0^4),
S = K L^4/B, tau = 12 mu L^6/(h0^3 B). Conditions for the stochastic regime, R in units
of L (paper, scaling): noise beats bending for R >> N^(-1/3) (2D) or (w^(1/2)/N^2)^(1/5)
(1D, w the lateral width over L); van der Waals stays below the noise for
R << (N^2/Gamma)^(1/6) (2D) or N/(Gamma^2 w)^(1/6) (1D); springs for R >> (S/N^4)^(1/2).
A window exists where the largest lower bound is below the smallest upper bound.

Spreading laws (non-dimensional, R the front position, V the blister's content, 0.0436
in 2D and 0.2144 in 1D for the paper's initial condition):
- deterministic, derived from the peeling law (physics notes; theory.front_radius),
  prefactors included;
- stochastic, R_s = (N^2 V t)^(1/(2d+2)) (the notes' scaling R_s^(2d+2) ~ N^2 V t with
  prefactor 1: the scaling fixes no prefactor).
The crossover time is where the two laws give the same R.
"""

import argparse
import json
import math
import sys

from .theory import AREA_1D, VOLUME_2D, front_radius

KB = 1.380649e-23  # J/K


class RegimeError(ValueError):
    """Inputs that do not make a regime estimate (one line for the user)."""


def regimes(B, kT, L, h0, mu=None, hamaker=None, K=None, dim=2, w=None, content=None):
    """The numbers of the paper's regime analysis for one membrane, as a dict."""
    for name, value in (("B", B), ("kT", kT), ("L", L), ("h0", h0), ("mu", mu),
                        ("hamaker", hamaker), ("K", K), ("w", w)):
        if value is not None and not (value > 0 and math.isfinite(value)):
            raise RegimeError(f"{name} must be a positive number (got {value})")
    if dim not in (1, 2):
        raise RegimeError(f"dim must be 1 or 2 (got {dim})")
    if dim == 1 and w is None:
        raise RegimeError("dim 1 needs the lateral width w")
    N = math.sqrt(2 * kT * L ** 2 / (B * h0 ** 2))
    out = {"dim": dim, "N": N}
    if mu is not None:
        out["tau_s"] = 12 * mu * L ** 6 / (h0 ** 3 * B)
    w_nd = None if w is None else w / L
    lower = {"bending": N ** (-1 / 3) if dim == 2 else (math.sqrt(w_nd) / N ** 2) ** (1 / 5)}
    upper = {}
    if hamaker is not None:
        out["Gamma"] = G = hamaker * L ** 4 / (B * h0 ** 4)
        upper["van der Waals"] = (N ** 2 / G) ** (1 / 6) if dim == 2 else N / (G ** 2 * w_nd) ** (1 / 6)
    if K is not None:
        out["S"] = S = K * L ** 4 / B
        lower["springs"] = math.sqrt(S / N ** 4)
    lo_name = max(lower, key=lower.get)
    out["R_min"], out["R_min_by"] = lower[lo_name], lo_name
    if upper:
        hi_name = min(upper, key=upper.get)
        out["R_max"], out["R_max_by"] = upper[hi_name], hi_name
    else:
        out["R_max"], out["R_max_by"] = math.inf, "none"
    out["window"] = out["R_min"] < out["R_max"]
    V = content if content is not None else (VOLUME_2D if dim == 2 else AREA_1D)
    out["content"] = V
    out["crossover_t"] = crossover_time(N, V, dim)
    out["crossover_R"] = stochastic_radius(out["crossover_t"], N, V, dim)
    return out


def stochastic_radius(t, N, V, dim):
    return (N ** 2 * V * t) ** (1 / (2 * dim + 2))


def crossover_time(N, V, dim, eps=0.01):
    """t where the deterministic and the stochastic laws give the same front radius."""
    f = lambda lt: math.log(front_radius(math.exp(lt), dim, eps, V)) - \
        math.log(stochastic_radius(math.exp(lt), N, V, dim))
    lo, hi = math.log(1e-30), math.log(1e30)
    if f(lo) * f(hi) > 0:
        return math.nan
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(lo) * f(mid) <= 0:
            hi = mid
        else:
            lo = mid
    return math.exp(0.5 * (lo + hi))


def _parser():
    p = argparse.ArgumentParser(prog="python -m tsblister.regimes",
                                description="Regimes of a fluctuating elastic blister (SI units).")
    p.add_argument("--B", type=float, help="bending stiffness [J]")
    p.add_argument("--B-kT", type=float, help="bending stiffness in units of kT")
    p.add_argument("--kT", type=float, help="thermal energy [J] (default 4e-21, the paper's)")
    p.add_argument("--T", type=float, help="temperature [K] (instead of --kT)")
    p.add_argument("--L", type=float, required=True, help="lateral size [m]")
    p.add_argument("--h0", type=float, required=True, help="initial height [m]")
    p.add_argument("--mu", type=float, help="viscosity [Pa s] (for tau)")
    p.add_argument("--hamaker", type=float, help="Hamaker constant [J]")
    p.add_argument("--hamaker-kT", type=float, help="Hamaker constant in units of kT")
    p.add_argument("--K", type=float, help="spring stiffness per area [N/m^3]")
    p.add_argument("--dim", type=int, default=2, help="1 or 2 (default 2)")
    p.add_argument("--w", type=float, help="lateral width in 1D [m]")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    return p


def main(argv=None):
    args = _parser().parse_args(argv)
    try:
        if args.T is not None and args.kT is not None:
            raise RegimeError("give --kT or --T, not both")
        kT = KB * args.T if args.T is not None else (args.kT if args.kT is not None else 4e-21)
        if (args.B is None) == (args.B_kT is None):
            raise RegimeError("give exactly one of --B and --B-kT")
        B = args.B if args.B is not None else args.B_kT * kT
        A = args.hamaker if args.hamaker_kT is None else args.hamaker_kT * kT
        out = regimes(B, kT, args.L, args.h0, args.mu, A, args.K, args.dim, args.w)
    except RegimeError as err:
        print(f"tsblister.regimes: error: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out, indent=2, allow_nan=True))
    else:
        for key, value in out.items():
            shown = f"{value:.4g}" if isinstance(value, float) else str(value)
            print(f"{key:>12}  {shown}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
