"""The `-blister_` options: one table of name, type, default and help, read from PETSc.

PETSc's options database is the only configuration system. Values are parsed here, in
Python, so that a bad value or a misspelt name gives one clear line (`InputError`) instead
of a PETSc traceback.
"""

import difflib
import os
from dataclasses import dataclass, field

from .steppers import BATCHED

PREFIX = "blister_"


class InputError(Exception):
    """Bad user input: printed as one line, exit status 2, nothing written."""


# What an option is to a restart. "model", "stream" and "schedule" options are the
# checkpoint's identity (checkpoint.identity): a restart that changes one is refused. "step"
# is identity when the run is noisy (the fixed step sets the noise), "history" when it is
# deterministic (the multistep history restarts on its schedule); "run" may change.
ROLES = ("model", "stream", "schedule", "step", "history", "run")


@dataclass(frozen=True)
class Option:
    name: str
    kind: str  # "real", "reals" (comma-separated), "int", "bool", "string" or "choice"
    default: object
    help: str
    choices: tuple = ()
    check: object = None  # (predicate, message) on the parsed value
    role: str = field(kw_only=True)  # one of ROLES: required, so that none is forgotten

    def __post_init__(self):
        if self.role not in ROLES:
            raise ValueError(f"option {self.name}: role {self.role!r} is not one of {ROLES}")

    @property
    def flag(self):
        return f"-{PREFIX}{self.name}"

    @property
    def default_text(self):
        """The default as it is given on the command line."""
        return ",".join(f"{v:g}" for v in self.default) if self.kind == "reals" else \
            str(self.default)


def _positive():
    return (lambda v: v > 0, "must be > 0")


def _nonnegative():
    return (lambda v: v >= 0, "must be >= 0")


OPTIONS = (
    # problem
    Option("dim", "int", 1, "space dimension", check=(lambda v: v in (1, 2), "must be 1 or 2"),
           role="model"),
    Option("L", "real", 1.0, "half-width of the domain [-L, L]^dim", check=_positive(),
           role="model"),
    Option("eps", "real", 0.01, "pre-wetted film thickness", check=_positive(), role="model"),
    Option("ic", "choice", "blister", "initial condition: eps + 1 - tanh(50|x|^2), or a flat film",
           choices=("blister", "flat"), role="model"),
    Option("h0", "real", 1.0, "film thickness of -blister_ic flat", check=_positive(),
           role="model"),
    Option("bc", "choice", "pinned", "boundary: h pinned, psi = 0, zero mass flux; or periodic",
           choices=("pinned", "periodic"), role="model"),
    Option("mobility", "choice", "entropy",
           "face mobility: entropy 2 hi^2 hj^2/(hi + hj) or arithmetic (hi^3 + hj^3)/2",
           choices=("entropy", "arithmetic"), role="model"),
    Option("jacobian", "choice", "analytic",
           "Newton's Jacobian: finite-difference coloring, or assembled analytic",
           choices=("fd", "analytic"), role="run"),
    Option("newton_htol", "real", 1e-8,
           "Newton has converged when the error left in h, max |dh| or from the second "
           "update on max |dh| rate/(1 - rate), is <= this * max |h| (or |F| <= -snes_atol)",
           check=_positive(), role="run"),
    Option("newton_kappa", "real", 0.01,
           "adaptive steps: Newton has also converged when the error left in h is <= this "
           "times the step's error tolerance, ts_atol + ts_rtol max |h| (Hairer and Wanner's "
           "kappa: the iteration error then stays below the truncation error; 0: htol only)",
           check=_nonnegative(), role="run"),
    Option("jacobian_pattern", "choice", "full",
           "analytic Jacobian's AIJ entries: full (the DMDA stencil, explicit zeros "
           "included: LU factors a node's rows as one I-node, twice as fast, and SOR smooths "
           "them as a block) or exact (its own entries, about half: faster products and "
           "Galerkin coarse operators for multigrid with point-block smoothers, "
           "options/stack_mg.opts)",
           choices=("full", "exact"), role="run"),
    Option("jacobian_reuse", "real", 1e-3,
           "analytic Jacobian: keep the last Newton iteration's Jacobian when that iteration "
           "moved h by at most this * max |h| (0: assemble it at every iteration)",
           check=_nonnegative(), role="run"),
    Option("pc_rebuild_its", "int", -1,
           "analytic Jacobian under a Krylov method: keep the preconditioner (its matrix and "
           "factorization) over Newton iterations and steps, and rebuild it only after a "
           "linear solve that failed or took this many iterations more than the first solve "
           "after the last rebuild (0: rebuild it at every Jacobian, as "
           "-snes_lag_preconditioner says; -1: 6 with the 2D deterministic default stacks, "
           "2 with the noisy ones, else 0)",
           check=(lambda v: v >= -1, "must be >= -1"), role="run"),
    # adhesion (docs/numerics.md: sign convention)
    Option("vdw", "real", 0.0, "van der Waals strength Gamma = A L^4/(B h0^4): p += Gamma/(3 h^3)",
           check=_nonnegative(), role="model"),
    Option("spring", "real", 0.0, "adhesive-spring strength S = K L^4/B: p += S (h - l)",
           check=_nonnegative(), role="model"),
    Option("spring_length", "real", 0.01, "rest length l of the springs (units of h0)",
           check=_positive(), role="model"),
    # noise
    Option("N", "real", 0.0, "noise strength N = sqrt(2 kT L^2/(B h0^2))", check=_nonnegative(),
           role="model"),
    Option("ito_correction", "bool", True,
           "with noise, add the Ito drift (N^2/2) sum_j dA_ij/dh_j that keeps the Gibbs "
           "measure invariant (docs/noise.md)", role="model"),
    Option("noise_scheme", "choice", "auto",
           "batched Metropolis-adjusted steps, exactly Gibbs-invariant (docs/noise.md): "
           "midpoint (implicit-midpoint proposal: the whole film in one move, 1D pinned; "
           "with -blister_block_size, in blocks, any grid) or metropolis (frozen-mobility "
           "proposal, any grid); TS schemes: ts_midpoint (the "
           "implicit midpoint step in TSTHETA, noise and mobility at the stage, refined on "
           "the Brownian bridge where it fails; not exact, and biased where the noise is "
           "strong and its modes stiff: docs/noise.md), implicit (Crank-Nicolson, frozen "
           "increment as a source) or explicit (added after the step); auto: midpoint in 1D "
           "pinned, midpoint in blocks of 4 in 2D, metropolis in 1D periodic",
           choices=("auto", "midpoint", "metropolis", "ts_midpoint", "implicit", "explicit"),
           role="stream"),
    Option("noise_depth", "int", 12,
           "ts_midpoint: a step whose Newton fails, or whose stage or end point has h <= 0, "
           "is redone as two half steps of the same Brownian path, at most this many levels "
           "below -blister_dt (then the run stops, status 4)",
           check=(lambda v: 0 <= v <= 20, "must be in [0, 20]"), role="run"),
    Option("block_size", "int", 0,
           "midpoint: cut the film into patches of this many nodes along each axis, whose "
           "faces make their own Metropolis moves with the rest of the film fixed, so the "
           "acceptance does not fall with the grid (any grid, 1D or 2D, pinned or periodic; "
           "0: the whole film in one move, 1D pinned only; docs/noise.md)",
           check=_nonnegative(), role="stream"),
    Option("batch", "int", 40, "midpoint and metropolis: members integrated together in one batch",
           check=(lambda v: v >= 1, "must be >= 1"), role="stream"),
    Option("noise_dt", "real", 0.0,
           "interval of the Brownian path's coarsest level (0: -blister_dt); -blister_dt = "
           "noise_dt/2^k runs the same path refined by Brownian bridges",
           check=_nonnegative(), role="stream"),
    Option("seed", "int", 0, "key of the counter-based random stream",
           check=(lambda v: 0 <= v < 2**64, "must be in [0, 2^64)"), role="stream"),
    Option("realizations", "int", 1, "ensemble size M (realizations 0..M-1)",
           check=(lambda v: v >= 1, "must be >= 1"), role="schedule"),
    Option("realization_first", "int", 0, "index of the first realization of this run",
           check=_nonnegative(), role="schedule"),
    Option("ensemble_groups", "int", 1,
           "split the ranks into this many groups that share out the realizations",
           check=(lambda v: v >= 1, "must be >= 1"), role="run"),
    Option("noise_floor", "real", 0.1,
           "positivity limiter: a node keeps at least this fraction of h against noise outflow",
           check=(lambda v: 0 < v < 1, "must be in (0, 1)"), role="model"),
    # time
    Option("t_end", "real", 1e-2, "final time", check=_positive(), role="schedule"),
    Option("dt", "real", 1e-8, "initial time step; with N > 0 the fixed step", check=_positive(),
           role="step"),
    Option("dt_doubling_times", "reals", (),
           "noisy batched schemes: the fixed step doubles at each of these times, so a run "
           "can start with the step the steep initial blister needs and grow it as the "
           "blister flattens (each time a multiple of the doubled step; every step a level "
           "of -blister_noise_dt's Brownian path; ignored at N = 0, whose steps adapt)",
           check=(lambda v: all(t > 0 for t in v) and all(a < b for a, b in zip(v, v[1:])),
                  "must be positive and increasing"), role="step"),
    # output
    Option("output", "string", "", "HDF5 output file (empty: no file)", role="run"),
    Option("save", "choice", "log", "spacing of the save times", choices=("log", "linear"),
           role="schedule"),
    Option("nsave", "int", 40, "number of save times (diagnostics rows)",
           check=(lambda v: v >= 1, "must be >= 1"), role="schedule"),
    Option("t_save_first", "real", 1e-6, "first save time of -blister_save log",
           check=_positive(), role="schedule"),
    Option("snapshot_every", "int", 1, "store h at every k-th save time (0: never)",
           check=_nonnegative(), role="schedule"),
    Option("quiet", "bool", False, "no progress lines", role="run"),
    # the blister region of the diagnostics (diagnostics.py)
    Option("contour", "real", 3.0,
           "the blister region: connected nodes with h > contour * eps around the maximum "
           "of h (3: the paper's h = 0.03 contour)",
           check=(lambda v: v > 1, "must be > 1"), role="schedule"),
    Option("fragment_fraction", "real", 0.1,
           "pieces of h > contour * eps apart from the one holding the maximum belong to the "
           "region when their excess volume int (h - eps)_+ is at least this fraction of "
           "that piece's (a blister split at a thin neck stays whole; film spikes stay out)",
           check=(lambda v: 0 < v <= 1, "must be in (0, 1]"), role="schedule"),
    Option("wall_gap", "real", 0.1,
           "say so (one line, and the output's wall_contact attribute) when the blister "
           "region of a realization comes within this distance of the boundary (0, or a "
           "flat film: never)",
           check=_nonnegative(), role="run"),
    Option("wall_action", "choice", "warn",
           "on -blister_wall_gap: warn and go on, or fail (exit status 4: the box is too "
           "small for the run to measure the blister)", choices=("warn", "fail"), role="run"),
    # checkpoints
    Option("checkpoint", "string", "", "checkpoint file, rewritten atomically (empty: none)",
           role="run"),
    Option("checkpoint_steps", "int", 1000,
           "write the checkpoint every this many steps (0: never); deterministic runs restart "
           "their BDF history there, checkpoint or not", check=_nonnegative(), role="history"),
    Option("checkpoint_seconds", "real", 600.0,
           "... and, noisy runs, at least every this many seconds of wall time (0: never); "
           "deterministic runs keep the step schedule, so the clock cannot change them",
           check=_nonnegative(),
           role="run"),
    Option("restart", "string", "", "continue the run saved in this checkpoint file", role="run"),
    Option("stop_at", "real", 0.0,
           "stop at this time with a checkpoint (N = 0: at the next regular checkpoint), "
           "keeping the schedule of t_end (0: run to t_end)",
           check=_nonnegative(), role="run"),
)

BY_NAME = {o.name.lower(): o for o in OPTIONS}


def _parse(opt, text):
    if opt.kind == "bool":
        t = text.strip().lower()
        if t in ("", "1", "true", "yes", "on"):
            return True
        if t in ("0", "false", "no", "off"):
            return False
        raise InputError(f"{opt.flag}: expected true or false, got '{text}'")
    if opt.kind == "string":
        return text
    if opt.kind == "choice":
        if text not in opt.choices:
            raise InputError(f"{opt.flag}: expected one of {', '.join(opt.choices)}, got '{text}'")
        return text
    if opt.kind == "reals":
        try:
            return tuple(float(part) for part in text.split(",") if part.strip())
        except ValueError:
            raise InputError(f"{opt.flag}: expected numbers separated by commas, got '{text}'") \
                from None
    try:
        return int(text) if opt.kind == "int" else float(text)
    except ValueError:
        raise InputError(f"{opt.flag}: expected {'an integer' if opt.kind == 'int' else 'a number'}, "
                         f"got '{text}'") from None


DEFAULT_BLOCK_2D = 4  # -blister_noise_scheme auto in 2D: blocks of 4 x 4 nodes


def read_options(database):
    """Return {name: value} for every option of the table; `database` maps name -> text.

    `database` is PETSc.Options().getAll() (keys without the leading dash). Unknown
    `-blister_` names are an error, with the closest known name as a hint.
    """
    given = {}
    for key, text in database.items():
        if key.lower().startswith(PREFIX):
            name = key[len(PREFIX):].lower()
            if name not in BY_NAME:
                close = difflib.get_close_matches(name, list(BY_NAME), n=1)
                hint = f" (did you mean -{PREFIX}{BY_NAME[close[0]].name}?)" if close else ""
                raise InputError(f"unknown option -{key}{hint}; -help lists the options")
            given[name] = "" if text is None else str(text)
    values = {}
    for key, opt in BY_NAME.items():
        value = _parse(opt, given[key]) if key in given else opt.default
        if opt.check is not None and not opt.check[0](value):
            raise InputError(f"{opt.flag}: {opt.check[1]} (got {value})")
        values[opt.name] = value
    if values["noise_scheme"] == "auto":
        one_to_one = values["dim"] == 1 and values["bc"] == "pinned"  # steppers.midpoint.Midpoint
        values["noise_scheme"] = "midpoint" if one_to_one or values["block_size"] or \
            values["dim"] == 2 else "metropolis"
        if values["dim"] == 2 and not values["block_size"]:
            values["block_size"] = DEFAULT_BLOCK_2D
    if values["block_size"] and values["noise_scheme"] != "midpoint":
        raise InputError(f"-{PREFIX}block_size: only -{PREFIX}noise_scheme midpoint moves "
                         f"blocks (got {values['noise_scheme']})")
    if values["N"] > 0:
        check_doubling_times(values)
    return values


def check_doubling_times(values):
    """Every step of the schedule starts on a multiple of itself, so that it is a node of the
    Brownian tree, and is -blister_noise_dt over a power of 2."""
    times, dt = values["dt_doubling_times"], values["dt"]
    if not times:
        return
    flag = f"-{PREFIX}dt_doubling_times"
    if values["noise_scheme"] not in BATCHED:
        raise InputError(f"{flag}: only the batched schemes ({', '.join(BATCHED)}) change "
                         f"their step (got -{PREFIX}noise_scheme {values['noise_scheme']})")
    for k, t in enumerate(times, start=1):
        step = dt * 2 ** k
        if abs(t / step - round(t / step)) > 1e-9 * t / step:
            raise InputError(f"{flag}: {t:g} is not a multiple of the step it starts "
                             f"({step:g} = -{PREFIX}dt times 2^{k})")
    largest = dt * 2 ** len(times)
    base = values["noise_dt"] or dt
    if base < largest * (1 - 1e-9):
        raise InputError(f"{flag}: the largest step {largest:g} exceeds the Brownian path's "
                         f"interval {base:g}: give -{PREFIX}noise_dt of at least {largest:g}")


def read_petsc_options(database):
    """`read_options` of a PETSc options database, marking every -blister_ option as used
    (they are read here, in Python, so that -options_left does not report them)."""
    params = read_options(database.getAll())
    for key in database.getAll():
        if key.startswith(PREFIX):
            database.getString(key)
    if database.hasName("ts_max_time"):  # PETSc's name for the final time: the same setting
        text = database.getString("ts_max_time")
        try:
            value = float(text)
        except (TypeError, ValueError):
            raise InputError(f"-ts_max_time: expected a number, got '{text}'") from None
        if not value > 0:
            raise InputError(f"-ts_max_time: must be > 0 (got {text})")
        if database.hasName(f"{PREFIX}t_end") and value != params["t_end"]:
            raise InputError(f"-ts_max_time {text} and -{PREFIX}t_end {params['t_end']:g} "
                             f"disagree: they are the same setting, give one")
        params["t_end"] = value
    return params


def check_output_path(path):
    """Refuse an output path that cannot be written, before anything is created."""
    if not path:
        return
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise InputError(f"-{PREFIX}output: folder '{os.path.dirname(path) or '.'}' does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"-{PREFIX}output: folder '{folder}' is not writable")
    if os.path.isdir(path):
        raise InputError(f"-{PREFIX}output: '{path}' is a folder")


def help_text():
    """The option table as -help prints it."""
    lines = ["tsblister options (prefix -blister_):"]
    for o in OPTIONS:
        kind = "|".join(o.choices) if o.kind == "choice" else o.kind
        fixed = {"step": " [fixed on a noisy restart]", "history": " [fixed on a deterministic "
                 "restart]", "run": ""}.get(o.role, " [fixed on restart]")
        lines.append(f"  {o.flag} <{o.default_text}> ({kind}): {o.help}{fixed}")
    lines.append("exit status: 0 finished (or stopped at -blister_stop_at), 2 bad input, "
                 "3 stopped by a signal (resumable: restart from the checkpoint), 4 the run "
                 "cannot go on")
    return "\n".join(lines)


def options_files(argv):
    """Check that every -options_file named on the command line is readable."""
    for i, arg in enumerate(argv):
        if arg == "-options_file":
            if i + 1 >= len(argv):
                raise InputError("-options_file: no file name given")
            path = argv[i + 1]
            if not os.path.isfile(path) or not os.access(path, os.R_OK):
                raise InputError(f"-options_file: cannot read '{path}'")
