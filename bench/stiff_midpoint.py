"""Why the unadjusted implicit midpoint (ts_midpoint) is biased where the noise is stiff: a
scalar toy with the structure of the film's modes (docs/noise.md, "Why ts_midpoint does not
converge to the exact scheme").

    dx = (-M(x) a x + kT M'(x)) dt + sqrt(2 kT M(x)) dW,   M(x) = exp(beta x),

whose invariant law is N(0, kT/a) for any mobility. The step is ts_midpoint's: drift and
noise at xb = (x + y)/2, plus w kT M'(xb) dt explicitly (w = 1/2: the Stratonovich split,
whose other half the midpoint's noise supplies through M(xb)). For a M dt << 1 the split
is right; for a M dt >> 1 the midpoint damps xb's fluctuation, so neither the mobility's
drift -a M'(x) x^2 nor the noise's half of the Ito drift appears, and the explicit half
is left over: <x> tends to w kT beta/a instead of 0, whatever dt. With w = 0 the opposite
holds (right when stiff, -kT beta/(2 a) when not). "filtered" tries w = 1/(2 + a M(x) dt),
the half passed through the step's own response (1 + a M dt/2)^-1.

    python bench/stiff_midpoint.py
"""

import argparse

import numpy as np


def run(z, w, a, kT, beta, chains, steps, rng):
    """(<x>, its SE over the chains, <x^2> a/kT) at a M(0) dt = z with explicit weight w
    ("filtered": 1/(2 + a M(x) dt), the half filtered by the step's own response)."""
    dt = z / a
    x = rng.normal(0.0, np.sqrt(kT / a), chains)
    total, square = np.zeros(chains), np.zeros(chains)
    burn = steps // 5
    for step in range(steps):
        xi = rng.standard_normal(chains)
        xb = x.copy()
        weight = 1.0 / (2.0 + a * np.exp(beta * x) * dt) if w == "filtered" else w
        for _ in range(30):  # Newton on 2 (xb - x) = dt (-M a xb + w kT M') + sqrt(2 kT dt M) xi
            m = np.exp(beta * xb)
            root = np.sqrt(2.0 * kT * dt * m)
            g = 2.0 * (xb - x) + dt * m * (a * xb - weight * kT * beta) - root * xi
            dg = (2.0 + dt * m * (a * (1.0 + beta * xb) - weight * kT * beta ** 2)
                  - 0.5 * beta * root * xi)
            xb = xb - g / dg
        x = 2.0 * xb - x
        if step >= burn:
            total += x
            square += x * x
    kept = steps - burn
    mean = total / kept  # chain means: independent, so their spread gives the SE
    return mean.mean(), mean.std(ddof=1) / np.sqrt(chains), square.mean() / kept * a / kT


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--a", type=float, default=100.0)
    ap.add_argument("--beta", type=float, default=3.0, help="M'/M: h^3 at h = 1")
    ap.add_argument("--chains", type=int, default=20000)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    rng, kT = np.random.default_rng(args.seed), 1.0
    print(f"a = {args.a:g}, kT = 1, M = exp({args.beta:g} x); exact: <x> = 0, <x^2> a/kT = 1; "
          f"{args.chains} chains of {args.steps} steps (the first fifth dropped), ± one SE "
          "over the chains\n")
    print("| a M dt | w | <x> | w kT beta/a (stiff limit) | -(1/2 - w) kT beta/a (smooth limit)"
          " | <x^2> a/kT |")
    print("|---|---|---|---|---|---|")
    for z in (0.1, 1.0, 10.0):
        for w in (0.0, 0.5, "filtered"):
            mean, se, var = run(z, w, args.a, kT, args.beta, args.chains, args.steps, rng)
            stiff, smooth = ("", "") if w == "filtered" else (
                f"{w * kT * args.beta / args.a:+.5f}", f"{-(0.5 - w) * kT * args.beta / args.a:+.5f}")
            print(f"| {z:g} | {w} | {mean:+.5f} ± {se:.5f} | {stiff} | {smooth} | {var:.3f} |")


if __name__ == "__main__":
    main()
