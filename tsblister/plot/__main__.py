"""`python -m tsblister.plot`: Figures 2 to 5 of the paper from a campaign's HDF5 files, and
a table of fitted exponents.

    python -m tsblister.plot CAMPAIGN_DIR --out FIG_DIR [--table TABLE.md]
        [--fit-1d 1e-4 1e-2] [--fit-2d 1e-4 end] [--collapse 1e-3 1e-2]

CAMPAIGN_DIR holds fig2_N*.h5 (2D: N = 0 and the noisy ensemble) and fig35_N*.h5 (1D:
N = 0 and ensembles for N > 0), as written by `python -m tsblister ... -blister_output`.
N, eps and dim are read from each file's /parameters, not from its name. Each figure is
written as FIG_DIR/figK.png and .pdf; a figure whose files are all absent is skipped with
a notice, and a panel whose file is absent says so. The exponent table (markdown) goes to
stdout and to --table. A missing or unreadable input: one line on stderr, exit status 2.

R is the second-moment radius of (h - eps)_+ (physics notes); for the self-similar profile
the front is at sqrt(7) R in 1D and at 2 R in 2D.
"""

import argparse
import sys
from pathlib import Path

try:
    import matplotlib  # noqa: F401
except ImportError:
    print("tsblister.plot: error: needs matplotlib: pip install 'tsblister[plot]'",
          file=sys.stderr)
    sys.exit(2)

import matplotlib.pyplot as plt  # noqa: E402

from .figures import FIGURES, STYLE, save  # noqa: E402
from .read import PROG, EmptyRun, PlotInputError, _reason, load_campaign, notice  # noqa: E402
from .tables import crossover_rows, exponent_rows, format_table  # noqa: E402



def _time(text):
    if text.lower() in ("end", "t_end"):
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a time: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"time must be > 0: {text!r}")
    return value


def parse_args(argv):
    p = argparse.ArgumentParser(prog=f"python -m {PROG}", description=__doc__.splitlines()[0])
    p.add_argument("campaign", type=Path, help="directory with fig2_N*.h5 and fig35_N*.h5")
    p.add_argument("--out", type=Path, required=True, help="directory for the figures")
    p.add_argument("--table", type=Path, help="also write the exponent table (markdown) here")
    p.add_argument("--fit-1d", nargs=2, type=_time, default=[1e-4, 1e-2],
                   metavar=("TMIN", "TMAX"), help="1D fit window (default 1e-4 1e-2)")
    p.add_argument("--fit-2d", nargs=2, type=_time, default=[1e-4, None],
                   metavar=("TMIN", "TMAX"), help="2D fit window; TMAX 'end' = the file's "
                   "last time (default 1e-4 end)")
    p.add_argument("--collapse", nargs=2, type=float, default=[1e-3, 1e-2],
                   metavar=("TMIN", "TMAX"), help="snapshot times of the Fig. 5 collapse "
                   "(default 1e-3 1e-2)")
    p.add_argument("--only", nargs="+", choices=sorted(FIGURES), help="just these figures")
    args = p.parse_args(argv)
    for name in ("fit_1d", "fit_2d"):
        lo, hi = getattr(args, name)
        if lo is None:
            p.error(f"--{name.replace('_', '-')}: TMIN must be a number")
        if hi is not None and hi <= lo:
            p.error(f"--{name.replace('_', '-')}: TMAX must exceed TMIN")
    return args


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        camp = load_campaign(args.campaign)
        try:
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise PlotInputError(f"--out {args.out}: cannot create ({_reason(err)})") from None
        with plt.rc_context(STYLE):
            for name, make in FIGURES.items():
                if args.only and name not in args.only:
                    continue
                try:
                    fig = make(camp, args)
                except EmptyRun as err:  # e.g. a run saved without snapshots
                    plt.close("all")
                    notice(f"{name} skipped: {err}")
                    continue
                if fig is not None:
                    paths = save(fig, args.out, name)
                    print(f"wrote {paths[0]} and .pdf")
        table = format_table(exponent_rows(camp, args.fit_1d, args.fit_2d),
                             crossover_rows(camp))
        print(table, end="")
        if args.table is not None:
            try:
                args.table.write_text(table)
            except OSError as err:
                raise PlotInputError(f"--table {args.table}: cannot write "
                                     f"({_reason(err)})") from None
    except PlotInputError as err:
        notice(str(err))
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
