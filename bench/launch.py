"""`python -m tsblister ARGS` under mpiexec from a bench script, in the checkout, with this
environment's tools on PATH; returns the wall time of the whole process."""

import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def tsblister(ranks, *args):
    bin_dir = Path(sys.executable).parent
    cmd = [str(bin_dir / "mpiexec"), "-n", str(ranks), sys.executable, "-m", "tsblister",
           *map(str, args)]
    env = dict(os.environ, PATH=f"{bin_dir}:{os.environ.get('PATH', '')}")
    started = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, cwd=ROOT)
    return time.perf_counter() - started
