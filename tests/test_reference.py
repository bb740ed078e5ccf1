"""The exact midpoint scheme against an independent integration of the same discrete SDE:
plain Euler-Maruyama written from the equations (bench/em_reference.py), below the explicit
limit of the stiffest mode, on the same Brownian path (docs/noise.md, "Why ts_midpoint does
not converge to the exact scheme")."""

import sys

import h5py
import numpy as np

from conftest import ROOT, run_cli

sys.path.insert(0, str(ROOT / "bench"))
from em_reference import diagnose, member_on_path  # noqa: E402

MEMBERS, T_END, LEVEL = 8, 1e-5, 12  # EM at dt = 1e-6/2^12 = 2.4e-10 (a_max dt < 1)


def euler_maruyama(orientation):
    x = np.linspace(-1.0, 1.0, 41)
    h0 = 0.01 + 1.0 - np.tanh(50.0 * x * x)
    marks = np.array([round(T_END / (1e-6 / 2 ** LEVEL))])
    out = np.zeros((MEMBERS, 1, x.size))
    for r in range(MEMBERS):
        h = h0.copy()
        member_on_path(h, x[1] - x[0], 32.0, 1e-6, LEVEL, round(T_END / 1e-6), marks, 2018, r,
                       out[r], orientation)
    return diagnose(out[:, 0])


def test_the_exact_midpoint_scheme_follows_euler_maruyama_on_its_path(tmp_path):
    """Realization by realization at t = 1e-5 (40 steps of options/n8.opts): the paired
    differences of R, the front and H are within 3 SE of zero, and their rms is under a
    quarter of that against EM on the mirror path, whose law is the same (measured: 1% to
    3%, against 10% to 15%), so only a path that is truly shared passes."""
    out = tmp_path / "exact.h5"
    proc = run_cli("-options_file", "options/n8.opts", "-blister_realizations", MEMBERS,
                   "-blister_t_end", T_END, "-blister_nsave", 2, "-blister_quiet",
                   "-blister_output", out)
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out) as f:
        exact = {k: f["ensemble"][k][:, -1] for k in ("R", "front", "H")}
        assert abs(f["diagnostics/t"][-1] - T_END) < 1e-12
    em, mirror = euler_maruyama(1.0), euler_maruyama(-1.0)
    for key in ("R", "front", "H"):
        rel = exact[key] / em[key] - 1.0
        apart = exact[key] / mirror[key] - 1.0
        assert abs(rel.mean()) < 3.0 * rel.std(ddof=1) / np.sqrt(MEMBERS), (key, rel)
        assert np.sqrt(np.mean(rel ** 2)) < 0.25 * np.sqrt(np.mean(apart ** 2)), (key, apart)
