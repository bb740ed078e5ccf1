"""tsblister's benchmark: prints tables and writes them to docs/performance.md.

    python bench/bench.py                   # the full benchmark (about 30 min on 2 cores)
    python bench/bench.py --quick --out -   # a smoke test of every part (a few minutes; stdout)

1. Cost of a noisy step per grid and solver stack (1 rank; in 2D "default" is the noisy
   default, GMRES right-preconditioned by a kept ILU(2)): wall time per step after one
   warm-up step, Newton and Krylov iterations per step, failed Newton solves, peak memory.
   The growth of the cost per step with the unknowns, per stack, from the second to the
   last 2D grid (81^2 to 321^2).
2. Deterministic runs against SciPy's solve_ivp(method="BDF", jac_sparsity=...) on the
   same grid, initial condition and tolerances (bench/scipy_reference.py, in its own
   process), tsblister on 1 and 2 ranks, with the largest relative difference of H(t).
3. 2D 161^2 noisy step: 1 rank against 2 ranks.
4. The growth of the multigrid step from 81^2 to 321^2 over longer runs (30 and 13 noise
   intervals, so that the 321^2 run meets the Newton failures of that grid; the cost is
   per interval, retried steps included), in pairs of runs that alternate the grids: mean
   and standard error over the pairs, per interval and per Newton iteration, and with
   321^2 also at the dt that gives it the relative noise of 81^2. The growth line of part 1
   compares single short runs (10 and 3 steps), whose times vary by up to 25%.
5. The 2D noisy step of ts_midpoint (N = 1, 1 rank), per noise interval with its
   refinements: 41^2 at Figure 2's dt (2e-7 on the path of 1.6e-6), 81^2 at the same dt and
   at 2e-7/16, the same relative noise, and 321^2 at 2e-7/16/256, with the default stack
   and with multigrid, in rounds that alternate the runs; median, minimum and maximum over
   the rounds, and the growth from 81^2 to 321^2 at the same relative noise, per interval,
   per Newton iteration and in PETSc's flops per Newton iteration.
6. The 2D default noisy step, the midpoint scheme in blocks of 4 (N = 1 and 4, 1 rank,
   bench/block_case.py in its own process, its partitions built first and the steps timed
   inside it after two warm-up steps): ms per member-step at 41^2, 81^2 and 161^2,
   dt = 2e-7, and at 321^2, dt = 2e-7/256 (the relative noise of 81^2), in rounds
   alternating the runs; median, minimum and maximum, the block moves a step and their
   acceptance, and the growth from 81^2 to 321^2 at the same relative noise.

Each case runs in its own process (bench/case.py) with a time limit; a case that fails or
runs out of time is reported as such in the table, not left out.
"""

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

STACKS = {
    "default": [],
    "ILU(2) rebuilt at every Jacobian, left-preconditioned (the noisy default of 2e1707e)": [
        "-ksp_pc_side", "left", "-blister_pc_rebuild_its", "0"],
    "kept LU + GMRES (the deterministic default)": [
        "-ksp_type", "gmres", "-ksp_rtol", "1e-2", "-ksp_max_it", "100", "-pc_type", "lu",
        "-blister_pc_rebuild_its", "6"],
    "LU": ["-options_file", "options/stack_lu.opts"],
    "lagged LU + GMRES": ["-options_file", "options/stack_lagged_lu.opts"],
    "MG (Galerkin)": ["-options_file", "options/stack_mg.opts"],
}
STEP_STACKS = {1: ["default", "MG (Galerkin)"], 2: list(STACKS)}
# Noisy step: N = 8 in 1D, N = 1 in 2D, at one dt on every grid; steps measured after one
# warm-up step. The noise's relative size grows as the grid is refined (2D: in an interval it
# moves the eps film by about 1% of its height at 81^2, 16% at 321^2).
NOISY = {1: dict(N=8, dt=1e-8), 2: dict(N=1, dt=1e-9)}
GRIDS = {1: [101, 201, 401, 801], 2: [41, 81, 161, 321]}
STEPS = {101: 200, 201: 200, 401: 200, 801: 200, 41: 20, 81: 10, 161: 5, 321: 3}
QUICK = dict(grids={1: [101], 2: [41]}, steps={101: 20, 41: 3})
GROWTH = ((81, 321), {81: 30, 321: 13}, 5)  # part 4: grids, noise intervals, pairs
# part 5: (nodes, dt, noise intervals, stack) of the ts_midpoint runs, and the rounds; the
# last two of a stack are a pair at the same relative noise (dt scaled as dx^4)
MIDPOINT = (((41, 2e-7, 60, "default"), (81, 2e-7, 30, "default"),
             (81, 2e-7 / 16, 30, "default"), (321, 2e-7 / 16 / 256, 6, "default"),
             (81, 2e-7 / 16, 30, "MG (Galerkin)"), (321, 2e-7 / 16 / 256, 6, "MG (Galerkin)")),
            5)
PARTS = [1, 2, 3, 4, 5, 6]


def growth_exponent(cost_lo, cost_hi, lo, hi, dim):
    """p in cost ~ (unknowns)^p between lo and hi nodes per side."""
    return np.log(cost_hi / cost_lo) / (dim * np.log(hi / lo))


def same_relative_noise(lo, hi):
    """Whether runs (nodes, dt, ...) lo and hi have dt scaled as dx^4: the same noise
    relative to the film."""
    return np.isclose(lo[1] * ((lo[0] - 1) / (hi[0] - 1)) ** 4, hi[1], rtol=1e-9)


def run_case(args, ranks=1, warm=1, timeout=600):
    """Run bench/case.py with PETSc options `args`; its JSON result, or {'error': why}."""
    cmd = [sys.executable, str(ROOT / "bench/case.py"), str(warm), *map(str, args),
           "-blister_quiet"]
    if ranks > 1:
        cmd = [str(BIN / "mpiexec"), "-n", str(ranks), *cmd]
    env = dict(os.environ, PATH=f"{BIN}:{os.environ.get('PATH', '')}")
    env.pop("PETSC_OPTIONS", None)
    try:
        r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"error": f"time limit {timeout} s"}
    for line in r.stdout.splitlines():
        if line.startswith("{"):
            return json.loads(line)
    last = (r.stderr.strip().splitlines() or ["no output"])[-1]
    return {"error": f"exit {r.returncode}: {last[:80]}"}


def noisy_args(dim, n, steps, dt=None):
    noise = NOISY[dim]
    dt = dt or noise["dt"]
    model = "options/n8.opts" if dim == 1 else "options/n0_2d.opts"
    args = ["-options_file", model, "-da_grid_x", n, "-blister_realizations", 1,
            "-blister_N", noise["N"], "-blister_dt", dt,
            "-blister_t_end", (steps + 1) * dt, "-blister_save", "linear",
            "-blister_nsave", 1, "-blister_snapshot_every", 0,
            "-blister_noise_scheme", "implicit", "-blister_noise_dt", 0]  # the TS scheme
    if dim == 2:
        args += ["-da_grid_y", n, "-ts_type", "theta", "-ts_theta_theta", 0.5,
                 "-ts_adapt_type", "none"]
    return args


def fmt_case(name, res):
    if "error" in res:
        return f"| {name} | {res['error']} | | | | |"
    return (f"| {name} | {res['ms_per_step']:.3g} | {res['newton_per_step']:.1f} | "
            f"{res['krylov_per_step']:.1f} | {res['failed_solves']} | {res['peak_mb']:.0f} |")


def section_steps(grids, steps, timeout):
    lines = []
    for dim in (1, 2):
        noise = NOISY[dim]
        lines += [f"### {dim}D noisy step (N = {noise['N']}, dt = {noise['dt']:g}, 1 rank)", "",
                  "| grid, stack | ms per step | Newton per step | Krylov per step | "
                  "failed solves | peak MB |", "|---|---|---|---|---|---|"]
        failed = {}  # a stack that failed on a grid is not tried on the finer ones
        cost = {}
        for n in grids[dim]:
            label = f"{n}" if dim == 1 else f"{n}^2"
            for name in STEP_STACKS[dim]:
                stack = STACKS[name]
                if name in failed:
                    res = {"error": f"not run: failed on {failed[name]}"}
                else:
                    res = run_case(noisy_args(dim, n, steps[n]) + stack, timeout=timeout)
                    if "error" in res and "Ratio between levels" not in res["error"]:
                        failed[name] = label
                lines.append(fmt_case(f"{label}, {name}", res))
                print(lines[-1], flush=True)
                cost[name, n] = res.get("ms_per_step")
        lines.append("")
        lo, hi = grids[dim][1 if dim == 2 and len(grids[dim]) > 2 else 0], grids[dim][-1]
        for name in STEP_STACKS[dim]:
            if hi > lo and cost.get((name, lo)) and cost.get((name, hi)):
                rate = growth_exponent(cost[name, lo], cost[name, hi], lo, hi, dim)
                lines.append(f"- {name}: cost per step grows as (unknowns)^{rate:.2f} from "
                             f"{lo} to {hi} nodes per side.")
                print(lines[-1], flush=True)
        lines.append("")
    return lines


def deterministic_run(args, ranks=1, timeout=900):
    """A whole deterministic run through bench/case.py: its JSON result with the process's
    wall time added, or {'error': why}."""
    start = time.perf_counter()
    res = run_case(args, ranks=ranks, warm=0, timeout=timeout)
    res["process_s"] = time.perf_counter() - start
    return res


def scipy_run(shape, t_eval, timeout):
    """bench/scipy_reference.py in its own process: {'H', 'solve_s', 'process_s'} or
    {'error': why} (time or memory limit)."""
    start = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, str(ROOT / "bench/scipy_reference.py"),
                            json.dumps({"shape": shape, "t_eval": list(t_eval)})],
                           capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"error": f"time limit {timeout:.0f} s"}
    if r.returncode:
        last = (r.stderr.strip().splitlines() or ["no output"])[-1]
        return {"error": f"exit {r.returncode}: {last[:80]}"}
    res = json.loads(r.stdout)
    res["process_s"] = time.perf_counter() - start
    return res


def _seconds(res):
    return res["error"] if "error" in res else f"{res['solve_s']:.3g} ({res['process_s']:.3g})"


def section_scipy(quick, timeout):
    model2 = ["-options_file", "options/n0_2d.opts"]
    cases = [("1D 201, to t = 1", ["-options_file", "options/n0.opts", "-blister_t_end", 1.0],
              (201,))]
    cases += [(f"2D {n}^2, to t = 1e-2", model2 + ["-da_grid_x", n, "-da_grid_y", n], (n, n))
              for n in (81, 161, 321)]
    if quick:
        cases = [("1D 101, to t = 1e-3", ["-options_file", "options/n0.opts", "-da_grid_x", 101,
                                          "-blister_t_end", 1e-3], (101,)),
                 ("2D 41^2, to t = 1e-4", model2 + ["-da_grid_x", 41, "-da_grid_y", 41,
                                                    "-blister_t_end", 1e-4], (41, 41))]
    lines = ["### Deterministic runs against SciPy (same grid, initial condition, rtol 1e-4, "
             "atol 1e-6; tsblister: its default solvers, adaptive BDF3; SciPy: "
             "solve_ivp(method=\"BDF\") on the h-only form with the Jacobian's sparsity, 1 "
             "core; seconds of the solve (of the whole process, with Python start-up and "
             "imports))", "",
             "| case | tsblister 1 rank | tsblister 2 ranks | SciPy | SciPy / tsblister, "
             "1 rank: solve (process) | SciPy / tsblister 2 ranks: solve (process) | max rel. "
             "diff. of H(t), 1 rank / 2 ranks |", "|---|---|---|---|---|---|---|"]
    for name, args, shape in cases:
        runs = [deterministic_run(args, ranks, timeout) for ranks in (1, 2)]
        t_eval = next((r["t_saved"] for r in runs if "error" not in r), None)
        ref = (scipy_run(shape, t_eval, timeout) if t_eval is not None
               else {"error": "not run: tsblister failed"})
        ratios, diffs = [], []
        for r in runs:
            if "error" in r or "error" in ref:
                ratios.append("")
                diffs.append("")
                continue
            ratios.append(f"{ref['solve_s'] / r['solve_s']:.2f} "
                          f"({ref['process_s'] / r['process_s']:.2f})")
            diffs.append(f"{np.max(np.abs(np.array(r['H_saved']) / ref['H'] - 1)):.1e}")
        lines.append(f"| {name} | {_seconds(runs[0])} | {_seconds(runs[1])} | {_seconds(ref)} | "
                     f"{ratios[0]} | {ratios[1]} | {' / '.join(diffs)} |")
        print(lines[-1], flush=True)
    lines.append("")
    return lines


def section_ranks(quick, timeout):
    n, steps = (41, 3) if quick else (161, 5)
    lines = [f"### 2D {n}^2 noisy step (N = 1, dt = 1e-9): 1 rank against 2 ranks", "",
             "| stack | 1 rank ms/step | 2 ranks ms/step | speed-up |", "|---|---|---|---|"]
    stacks = {"default (kept ILU(2); 2 ranks: ASM + ILU(2) blocks)": [],
              "MG (Galerkin)": STACKS["MG (Galerkin)"]}
    for name, extra in stacks.items():
        one = run_case(noisy_args(2, n, steps) + extra, timeout=timeout)
        two = run_case(noisy_args(2, n, steps) + extra, ranks=2, timeout=timeout)
        if "error" in one or "error" in two:
            lines.append(f"| {name} | {one.get('error', '')} | {two.get('error', '')} | |")
        else:
            lines.append(f"| {name} | {one['ms_per_step']:.4g} | {two['ms_per_step']:.4g} | "
                         f"{one['ms_per_step'] / two['ms_per_step']:.2f} |")
        print(lines[-1], flush=True)
    lines.append("")
    return lines


def section_growth(quick, timeout):
    """Part 4: the multigrid step's growth, in pairs of runs alternating the grids, split
    into Newton iterations per interval (the problem's and the cycle's share) and the cost
    of one Newton iteration (the solver's and the memory's share). At one dt the noise is
    (hi/lo)^2 times larger relative to h on the fine grid (it moves h by N h^(3/2)
    sqrt(dt)/dx^2), so each pair also runs the fine grid at dt (dx_hi/dx_lo)^4: the same
    relative noise, a problem of the same difficulty."""
    (lo, hi), steps, pairs = ((41, 81), {41: 5, 81: 3}, 2) if quick else GROWTH
    name = "MG (Galerkin)"
    dt = NOISY[2]["dt"]
    matched = dt * ((lo - 1) / (hi - 1)) ** 4
    runs = ((lo, dt), (hi, dt), (hi, matched))
    lines = [f"### 2D noisy {name} step, {lo}^2 against {hi}^2: pairs of runs "
             f"({steps[lo]} and {steps[hi]} noise intervals after a warm-up step; {hi}^2 at "
             f"dt = {dt:g} and at {matched:.4g}, the same relative noise as {lo}^2)", "",
             f"| pair | {lo}^2 ms/interval | Newton/interval | {hi}^2 ms/interval | "
             "Newton/interval | failed solves | growth exponent: per interval | per Newton "
             f"iteration | {hi}^2 at dt {matched:.4g}: ms/interval | Newton/interval | failed "
             "solves | growth exponent per interval, same relative noise |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    rates, newton = [], None
    for k in range(pairs):
        res = [run_case(noisy_args(2, n, steps[n], step) + STACKS[name], timeout=timeout)
               for n, step in runs]
        if any("error" in r for r in res):
            lines.append(f"| {k + 1} | {res[0].get('error', '')} | | {res[1].get('error', '')} "
                         f"| | | | | {res[2].get('error', '')} | | | |")
            print(lines[-1], flush=True)
            continue
        # per noise interval: a failed solve's retry adds a step to its interval
        ms, newton = ([r[key] * r["steps"] / steps[n] for r, (n, _) in zip(res, runs)]
                      for key in ("ms_per_step", "newton_per_step"))
        rates.append([growth_exponent(ms[0], ms[1], lo, hi, 2),
                      growth_exponent(ms[0] / newton[0], ms[1] / newton[1], lo, hi, 2),
                      growth_exponent(ms[0], ms[2], lo, hi, 2)])
        lines.append(f"| {k + 1} | {ms[0]:.3g} | {newton[0]:.2f} | {ms[1]:.4g} | {newton[1]:.2f} "
                     f"| {res[1]['failed_solves']} | {rates[-1][0]:.3f} | {rates[-1][1]:.3f} "
                     f"| {ms[2]:.4g} | {newton[2]:.2f} | {res[2]['failed_solves']} "
                     f"| {rates[-1][2]:.3f} |")
        print(lines[-1], flush=True)
    lines.append("")
    if len(rates) > 1:
        mean = np.mean(rates, axis=0)
        se = np.std(rates, axis=0, ddof=1) / np.sqrt(len(rates))
        from_newton = [growth_exponent(newton[0], fine, lo, hi, 2) for fine in newton[1:]]
        lines += [f"- Growth exponent at dt = {dt:g} on both grids, per interval: {mean[0]:.3f} "
                  f"± {se[0]:.3f}; per Newton iteration: {mean[1]:.3f} ± {se[1]:.3f}; from the "
                  f"Newton iterations per interval: {from_newton[0]:.3f}.",
                  f"- At the same relative noise ({hi}^2 at dt = {matched:.4g}), per interval: "
                  f"{mean[2]:.3f} ± {se[2]:.3f}; from the Newton iterations per interval: "
                  f"{from_newton[1]:.3f}.",
                  f"- Mean ± standard error over {len(rates)} pairs; every run computes the same "
                  "numbers, so the spread is the machine's timing noise.", ""]
        print("\n".join(lines[-4:-1]), flush=True)
    return lines


def midpoint_args(n, dt, intervals):
    """A 2D ts_midpoint run of `intervals` noise intervals after a warm-up one, on the
    Brownian path of 8 dt (Figure 2's 1.6e-6 at dt = 2e-7); the later options win."""
    return noisy_args(2, n, intervals, dt) + ["-blister_noise_scheme", "ts_midpoint",
                                              "-blister_noise_dt", 8 * dt]


def section_midpoint(quick, timeout):
    """Part 5: the ts_midpoint step, per noise interval (a refined interval takes more
    steps), in rounds that alternate the runs, so a drift of the machine's speed reaches
    every run alike; then the growth of that cost from the first grid of a stack to its
    last at the same relative noise (dt scaled as dx^4), per interval and per Newton
    iteration, one exponent a round (the last two runs of each stack)."""
    runs, rounds = (((21, 1.6e-6, 5, "default"), (41, 2e-7, 5, "default"),
                     (41, 2e-7 / 16, 5, "default"), (81, 2e-7 / 256, 3, "default")), 2) \
        if quick else MIDPOINT
    lines = ["### 2D noisy step of ts_midpoint (N = 1, 1 rank): ms per noise "
             f"interval, median (min to max) of {rounds} rounds alternating the runs", "",
             "| grid | dt | stack | intervals | ms per interval | Newton per interval | Krylov "
             "per interval | refined intervals |", "|---|---|---|---|---|---|---|---|"]
    ms = {run: [] for run in runs}
    newton = {run: [] for run in runs}
    flops = {}  # PETSc flops per Newton iteration: the same in every round
    last = {}
    for _ in range(rounds):
        for run in runs:
            n, dt, intervals, stack = run
            res = run_case(midpoint_args(n, dt, intervals) + STACKS[stack], timeout=timeout)
            if "error" not in res:
                per = res["steps"] / intervals
                ms[run].append(res["ms_per_step"] * per)
                newton[run].append(res["newton_per_step"] * per)
                last[run] = (res["krylov_per_step"] * per, res["steps"] - intervals)
                flops[run] = res["flops_per_step"] / res["newton_per_step"]
            else:
                ms[run].append(float("nan"))
                newton[run].append(float("nan"))
    for run in runs:
        n, dt, intervals, stack = run
        v = [x for x in ms[run] if x == x]
        if not v:
            lines.append(f"| {n}^2 | {dt:.4g} | {stack} | {intervals} | failed | | | |")
        else:
            krylov, refined = last[run]
            lines.append(f"| {n}^2 | {dt:.4g} | {stack} | {intervals} | {np.median(v):.3g} "
                         f"({min(v):.3g} to {max(v):.3g}) | {np.nanmedian(newton[run]):.2f} | "
                         f"{krylov:.1f} | {refined} |")
        print(lines[-1], flush=True)
    lines.append("")
    for stack in dict.fromkeys(run[3] for run in runs):
        own = [run for run in runs if run[3] == stack]
        if len(own) < 2:
            continue
        lo, hi = own[-2:]
        if not same_relative_noise(lo, hi):
            continue  # not a pair at the same relative noise
        per_interval = [growth_exponent(a, b, lo[0], hi[0], 2) for a, b in zip(ms[lo], ms[hi])]
        per_newton = [growth_exponent(a / na, b / nb, lo[0], hi[0], 2) for a, b, na, nb in
                      zip(ms[lo], ms[hi], newton[lo], newton[hi])]
        work = (f", PETSc flops per Newton iteration "
                f"{growth_exponent(flops[lo], flops[hi], lo[0], hi[0], 2):.3f}"
                if lo in flops and hi in flops else "")
        lines.append(f"- {stack}: from {lo[0]}^2 to {hi[0]}^2 at the same relative noise the "
                     "cost grows as (unknowns)^p, p per interval "
                     f"{', '.join(f'{x:.2f}' for x in per_interval)}, per Newton iteration "
                     f"{', '.join(f'{x:.2f}' for x in per_newton)} (one a round){work}.")
        print(lines[-1], flush=True)
    lines.append("")
    return lines


BLOCK_RUNS = ((41, 2e-7, 4, 1.0), (41, 2e-7, 4, 4.0), (81, 2e-7, 4, 1.0),
              (161, 2e-7, 4, 1.0), (321, 2e-7 / 256, 4, 1.0))


def section_blocks(quick, timeout):
    """Part 6: the midpoint scheme in blocks, ms per member-step (4 members, 5 steps after
    two warm-up steps; quick: 21^2, 2 steps), in rounds that alternate the runs."""
    runs, rounds, steps = (((21, 2e-7, 4, 1.0),), 1, 2) if quick else (BLOCK_RUNS, 5, 5)
    lines = ["### 2D noisy step of the midpoint scheme in blocks, the 2D default (1 rank): ms "
             f"per member-step, median (min to max) of {rounds} rounds alternating the runs",
             "", "| grid | dt | block size | N | ms per member-step | moves a step | accepted |",
             "|---|---|---|---|---|---|---|"]
    got = {run: [] for run in runs}
    for _ in range(rounds):
        for run in runs:
            n, dt, block, N = run
            cmd = [sys.executable, str(ROOT / "bench/block_case.py"), str(n), repr(dt),
                   str(block), "4", str(steps), repr(N)]
            try:
                out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                                     check=True).stdout
                got[run].append(json.loads(out.strip().splitlines()[-1]))
            except (subprocess.SubprocessError, ValueError, IndexError):
                got[run].append(None)
    for run in runs:
        n, dt, block, N = run
        ok = [r for r in got[run] if r is not None]
        if not ok:
            lines.append(f"| {n}^2 | {dt:g} | {block} | {N:g} | failed | | |")
        else:
            ms = [r["ms_per_member_step"] for r in ok]
            lines.append(f"| {n}^2 | {dt:g} | {block} | {N:g} | {np.median(ms):.3g} "
                         f"({min(ms):.3g} to {max(ms):.3g}) | {ok[-1]['moves']:.0f} | "
                         f"{ok[-1]['accepted']:.3f} |")
        print(lines[-1], flush=True)
    lines.append("")
    lo, hi = runs[min(2, len(runs) - 1)], runs[-1]  # 81^2 and 321^2
    if hi[0] == 321 and same_relative_noise(lo, hi):
        p = [growth_exponent(a["ms_per_member_step"], b["ms_per_member_step"], lo[0], hi[0], 2)
             for a, b in zip(got[lo], got[hi]) if a is not None and b is not None]
        lines += [f"- From {lo[0]}^2 to {hi[0]}^2 at the same relative noise (dt scaled as "
                  f"dx^4) a member-step costs (unknowns)^p, p = "
                  f"{', '.join(f'{x:.2f}' for x in p)} (one a round).", ""]
        print(lines[-2], flush=True)
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small grids, few steps")
    parser.add_argument("--out", default=str(ROOT / "docs/performance.md"),
                        help="markdown file for the tables ('-': stdout only)")
    parser.add_argument("--timeout", type=float, default=150, help="seconds per case")
    parser.add_argument("--parts", type=int, nargs="+", default=PARTS, choices=PARTS,
                        help="the parts to run (the list above)")
    a = parser.parse_args(argv)
    grids = QUICK["grids"] if a.quick else GRIDS
    steps = QUICK["steps"] if a.quick else STEPS
    started = time.perf_counter()
    chosen = sorted(set(a.parts))
    command = "python bench/bench.py" + (" --quick" if a.quick else "") + \
        ("" if chosen == PARTS else " --parts " + " ".join(map(str, chosen)))
    head = [f"Command: `{command}`; {datetime.date.today().isoformat()}, {os.cpu_count()} cores "
            f"({platform.processor() or platform.machine()}), Python {platform.python_version()}.",
            ""]
    print("\n".join(head), flush=True)
    parts = {1: lambda: section_steps(grids, steps, a.timeout),
             2: lambda: section_scipy(a.quick, 3 * a.timeout),
             3: lambda: section_ranks(a.quick, a.timeout),
             4: lambda: section_growth(a.quick, a.timeout),
             5: lambda: section_midpoint(a.quick, a.timeout),
             6: lambda: section_blocks(a.quick, a.timeout)}
    body = [line for k in chosen for line in parts[k]()]
    total = f"Benchmark wall time: {time.perf_counter() - started:.0f} s."
    print(total)
    if a.out != "-":
        Path(a.out).write_text("\n".join(["# Performance", "", *head, *body, total, ""]))


if __name__ == "__main__":
    main()
