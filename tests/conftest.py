"""Shared helpers: PETSc in-process, and the command line in a subprocess."""

import os
import subprocess
import sys
from pathlib import Path

import petsc4py
import pytest

petsc4py.init([sys.argv[0]])
from petsc4py import PETSc  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def run_cli(*args, ranks=1, timeout=600):
    """Run `python -m tsblister ARGS` (under mpiexec -n RANKS when RANKS > 1)."""
    cmd = [sys.executable, "-m", "tsblister", *map(str, args)]
    if ranks > 1:
        cmd = [str(BIN / "mpiexec"), "-n", str(ranks), *cmd]
    env = dict(os.environ, PATH=f"{BIN}:{os.environ.get('PATH', '')}")
    env.pop("PETSC_OPTIONS", None)
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def petsc_options():
    """Set PETSc options for one test; afterwards the database is as it was before."""
    opts = PETSc.Options()
    before = opts.getAll()

    def setter(**values):
        for key, value in values.items():
            opts[key] = value

    yield setter
    for key, value in opts.getAll().items():
        if key not in before:
            opts.delValue(key)
        elif before[key] != value:
            opts[key] = before[key]
