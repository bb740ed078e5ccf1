"""Cost of the batched Metropolis ensembles: microseconds per realization-step.

For each case, batch size B and rank count, runs `python -m tsblister` with M members
(-blister_batch B) for S and for 2S steps, --repeat times in turn, and prints the median
wall time of the whole process (start-up included) over (M x 2S), the median marginal cost
(wall(2S) - wall(S))/(M x S) over the pairs, which leaves out start-up, and the acceptance.
The TS scheme (-blister_noise_scheme implicit, one member after another) is measured
alongside.

    python bench/batch.py            # about 15 minutes here
    python bench/batch.py --quick
"""

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

CASES = {  # name: (options, batched schemes)
    "1D 41 nodes (options/n8.opts)": (["-options_file", "options/n8.opts"],
                                      ("midpoint", "metropolis")),
    "1D 161 nodes": (["-options_file", "options/n8.opts", "-da_grid_x", "161"],
                     ("midpoint", "metropolis")),
    "2D 41^2, N = 1": (["-options_file", "options/n0_2d.opts", "-da_grid_x", "41",
                        "-da_grid_y", "41", "-blister_N", "1", "-blister_dt", "1e-8",
                        "-blister_noise_dt", "1e-8", "-ts_type", "theta", "-ts_adapt_type",
                        "none"], ("metropolis",)),
}
# each scheme's production step on the 1D cases (docs/noise.md); 2D runs its case's dt
STEP = {"midpoint": "2.5e-7", "metropolis": "3.125e-8", "implicit": "3.125e-8"}


def last(args, flag):
    """The value of the last `flag` in an argument list (the one tsblister takes)."""
    return args[len(args) - args[::-1].index(flag)]


def measure(args, members, steps, ranks, out):
    dt = float(last(args, "-blister_dt"))
    cmd = [sys.executable, "-m", "tsblister", *args, "-blister_realizations", str(members),
           "-blister_t_end", repr(steps * dt), "-blister_nsave", "2", "-blister_quiet",
           "-blister_output", str(out)]
    if ranks > 1:
        cmd = [str(BIN / "mpiexec"), "-n", str(ranks)] + cmd
    env = dict(os.environ, PATH=f"{BIN}:{os.environ.get('PATH', '')}")
    started = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, cwd=ROOT, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - started
    with h5py.File(out, "r") as f:
        group = f["ensemble"] if members > 1 else f["interventions"]
        rejected = group["rejections"][()]
        rejected = rejected[..., -1].sum() if rejected.ndim > 1 else rejected[-1]
    return wall, 1e6 * wall / (members * steps), 1 - rejected / (members * steps)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps, one case")
    ap.add_argument("--case", help="only the cases whose name starts with this")
    ap.add_argument("--repeat", type=int, default=3, help="pairs of runs per row (median)")
    args = ap.parse_args()
    os.makedirs(ROOT / "out", exist_ok=True)
    out = ROOT / "out" / "bench_batch.h5"
    print("| case | scheme | M | B | ranks | 2S steps | wall (s) | µs per realization-step, "
          "whole process | µs per realization-step, marginal | accepted |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, (case, schemes) in CASES.items():
        two_d = name.startswith("2D")
        if (args.quick and name != "1D 41 nodes (options/n8.opts)") or \
                (args.case and not name.startswith(args.case)):
            continue
        steps = 10 if args.quick else (40 if two_d else (100 if "161" in name else 500))
        members = 20 if two_d else 40
        runs = [(scheme, members, b, r) for scheme in schemes
                for b in (1, 8, 20 if two_d else 40) for r in (1, 2)]
        runs.append(("implicit", 1 if two_d else 4, 1, 1))
        for scheme, m, b, ranks in runs:
            extra = case + ["-blister_noise_scheme", scheme, "-blister_batch", str(b)]
            if not two_d:
                extra += ["-blister_dt", STEP[scheme]]
            if scheme == "implicit":  # one increment per step
                extra += ["-blister_noise_dt", last(extra, "-blister_dt")]
            pairs = [(measure(extra, m, steps, ranks, out)[0], measure(extra, m, 2 * steps,
                                                                      ranks, out))
                     for _ in range(1 if args.quick else args.repeat)]
            wall = float(np.median([long[0] for _, long in pairs]))
            per, acc = 1e6 * wall / (m * 2 * steps), pairs[0][1][2]
            marginal = float(np.median([1e6 * (long[0] - short) / (m * steps)
                                        for short, long in pairs]))
            acc_text = f"{acc:.3f}" if scheme != "implicit" else "(no test)"
            batch = b if scheme != "implicit" else 1
            print(f"| {name} | {scheme}, dt {last(extra, '-blister_dt')} | {m} | {batch} | "
                  f"{ranks} | {2 * steps} | {wall:.2f} | {per:.0f} | {marginal:.0f} | "
                  f"{acc_text} |", flush=True)


if __name__ == "__main__":
    main()
