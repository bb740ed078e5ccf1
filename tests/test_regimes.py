"""The regime calculator against the paper's lipid example and by construction."""

import json
import subprocess
import sys

import pytest

from conftest import ROOT
from tsblister.regimes import RegimeError, regimes
from tsblister.theory import front_radius

KT = 4e-21
LIPID = dict(kT=KT, L=1e-6, h0=5e-8, hamaker=10 * KT, K=1e7)


@pytest.mark.parametrize("b_kT, N, Gamma, S", [(10, 8.944, 1.6e5, 250), (100, 2.828, 1.6e4, 25)])
def test_paper_lipid_example(b_kT, N, Gamma, S):
    out = regimes(B=b_kT * KT, dim=2, **LIPID)
    assert out["N"] == pytest.approx(N, rel=1e-3)
    assert out["Gamma"] == pytest.approx(Gamma, rel=1e-9)
    assert out["S"] == pytest.approx(S, rel=1e-9)
    assert out["R_min"] == pytest.approx(max(N ** (-1 / 3), (S / N ** 4) ** 0.5), rel=1e-3)
    assert out["R_max"] == pytest.approx((N ** 2 / Gamma) ** (1 / 6), rel=1e-3)
    assert out["window"] is False  # the paper: van der Waals closes the window


def test_window_without_van_der_waals_and_crossover():
    out = regimes(B=10 * KT, kT=KT, L=1e-6, h0=5e-8, K=1e7, dim=2)
    assert out["R_max"] == float("inf") and out["window"] is True
    t, N, V = out["crossover_t"], out["N"], out["content"]
    assert front_radius(t, 2, 0.01, V) == pytest.approx((N ** 2 * V * t) ** (1 / 6), rel=1e-9)


@pytest.mark.parametrize("kwargs, needle", [
    (dict(B=-1.0, kT=KT, L=1e-6, h0=5e-8), "B must be a positive number"),
    (dict(B=4e-20, kT=KT, L=0.0, h0=5e-8), "L must be a positive number"),
    (dict(B=4e-20, kT=KT, L=1e-6, h0=5e-8, dim=1), "dim 1 needs the lateral width w"),
    (dict(B=4e-20, kT=KT, L=1e-6, h0=5e-8, dim=3), "dim must be 1 or 2"),
])
def test_bad_inputs(kwargs, needle):
    with pytest.raises(RegimeError, match=needle):
        regimes(**kwargs)


def test_command_line_table_json_and_errors():
    base = [sys.executable, "-m", "tsblister.regimes", "--B-kT", "10", "--L", "1e-6",
            "--h0", "5e-8", "--hamaker-kT", "10", "--K", "1e7", "--mu", "1e-3"]
    r = subprocess.run(base + ["--json"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["N"] == pytest.approx(8.944, rel=1e-3) and out["tau_s"] == pytest.approx(2400)
    r = subprocess.run(base, cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0 and "window  False" in r.stdout
    r = subprocess.run(base + ["--h0", "-1"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip() == "tsblister.regimes: error: h0 must be a positive number (got -1.0)"
