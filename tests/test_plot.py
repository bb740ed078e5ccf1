"""tsblister.plot on tiny synthetic campaign files (h5py only, no PETSc run)."""

import math
import subprocess
import sys

import h5py
import numpy as np
import pytest

from tsblister.theory import AREA_1D, front_radius

EPS = 0.01
T = np.concatenate([[0.0], np.geomspace(1e-5, 1e-2, 31)])
B_DET = 2 / 17
A_DET = 0.35  # R(N = 0) = A_DET t^(2/17); R(N > 0) = t^(1/4)
T_CROSS = (1.1 * A_DET) ** (1 / (0.25 - B_DET))  # where t^(1/4) = 1.1 A_DET t^(2/17)


def profile(coords, R, H, dim):
    """eps + H (1 - r^2/W^2)_+^2 with the front W = sqrt(7) R (1D) or 2 R (2D)."""
    W = (math.sqrt(7) if dim == 1 else 2.0) * R
    r2 = sum(c ** 2 for c in coords)
    return EPS + H * np.clip(1 - r2 / W ** 2, 0, None) ** 2


def write_run(path, dim, N, M, R, H, nx=33):
    """A campaign file in the layout of tsblister.output (M > 1: an ensemble)."""
    x = np.linspace(-1, 1, nx)
    coords = np.meshgrid(x, x) if dim == 2 else [x]
    h = np.array([profile(coords, r, hh, dim) for r, hh in zip(R, H)])
    rng = np.random.default_rng(1)
    with h5py.File(path, "w") as f:
        f.attrs["status"] = "finished"
        p = f.create_group("parameters")
        p.attrs["N"], p.attrs["dim"], p.attrs["eps"], p.attrs["realizations"] = N, dim, EPS, M
        d = f.create_group("diagnostics")
        d["t"], d["R"], d["H"], d["mass"] = T, R, H, np.full(T.size, 0.23)
        d["front"] = (math.sqrt(7) if dim == 1 else 2.0) * np.asarray(R)
        d["X"] = np.zeros((T.size, 2)) if dim == 2 else np.zeros(T.size)
        s = f.create_group("snapshots")
        s["t"], s["h"] = T, h
        g = f.create_group("grid")
        g["x"] = x
        if dim == 2:
            g["y"] = x
        if M > 1:
            e = f.create_group("ensemble")
            for name, mean in (("R", R), ("H", H), ("front", d["front"][...]),
                               ("mass", d["mass"][...])):
                e[name] = np.tile(mean, (M, 1))  # identical realizations: mean exact
                e[f"{name}_mean"], e[f"{name}_sem"] = mean, np.full(T.size, 0.01) * mean
            e["h_mean"] = h + 0.002 * rng.standard_normal(h.shape)


def campaign(directory, parts=("fig2", "fig35")):
    R0, H0 = A_DET * np.maximum(T, 1e-6) ** B_DET, 0.1 * np.maximum(T, 1e-6) ** (-B_DET)
    Rs, Hs = np.maximum(T, 1e-6) ** 0.25, 0.05 * np.maximum(T, 1e-6) ** -0.25
    if "fig2" in parts:
        R2 = 0.3 * np.maximum(T, 1e-6) ** (1 / 11)
        H2 = 0.3 * np.maximum(T, 1e-6) ** (-2 / 11)
        write_run(directory / "fig2_N0.h5", 2, 0.0, 1, R2, H2, nx=17)
        write_run(directory / "fig2_N1.h5", 2, 1.0, 2, 1.05 * R2, 0.95 * H2, nx=17)
    if "fig35" in parts:
        write_run(directory / "fig35_N0.h5", 1, 0.0, 1, R0, H0)
        write_run(directory / "fig35_N8.h5", 1, 8.0, 3, Rs, Hs)
        # the name says 5, the parameters say 5.3: the parameters win
        write_run(directory / "fig35_N5.h5", 1, 5.3, 3, 0.9 * Rs + 0.1 * R0, Hs)


def plot(*args):
    cmd = [sys.executable, "-m", "tsblister.plot", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def table_rows(text, header_start):
    """The markdown table whose header starts with `header_start`, as dicts by file."""
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(header_start))
    head = [c.strip() for c in lines[i].strip("|").split("|")]
    rows = {}
    for line in lines[i + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0]] = dict(zip(head, cells))
    return rows


def test_campaign_figures_and_table(tmp_path):
    data, out, table = tmp_path / "camp", tmp_path / "figs", tmp_path / "table.md"
    data.mkdir()
    campaign(data)
    res = plot(data, "--out", out, "--table", table)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    for k in (2, 3, 4, 5):
        for ext in ("png", "pdf"):
            assert (out / f"fig{k}.{ext}").stat().st_size > 1000
    text = table.read_text()
    assert text in res.stdout
    rows = table_rows(text, "| file | dim |")
    assert set(rows) == {"fig2_N0.h5", "fig2_N1.h5", "fig35_N0.h5", "fig35_N5.h5",
                         "fig35_N8.h5"}
    assert rows["fig35_N5.h5"]["N"] == "5.3"
    b, se = (float(v) for v in rows["fig35_N8.h5"]["b_R ± SE"].split("±"))
    assert abs(b - 0.25) < 1e-6 and se < 1e-6
    assert abs(float(rows["fig35_N0.h5"]["b_R ± SE"].split("±")[0]) - B_DET) < 1e-6
    assert abs(float(rows["fig2_N0.h5"]["b_H ± SE"].split("±")[0]) + 2 / 11) < 1e-6
    front = table_rows(text, "| file | dim | N | M | fit window | b_front")
    assert abs(float(front["fig35_N8.h5"]["b_front ± SE"].split("±")[0]) - 0.25) < 1e-6
    last_R = float(front["fig35_N8.h5"]["<R>"].split("±")[0])
    assert last_R == pytest.approx(T[-1] ** 0.25, abs=1e-4)
    cross = table_rows(text, "| file | N | M | t_x")
    assert float(cross["fig35_N8.h5"]["t_x"]) == pytest.approx(T_CROSS, rel=1e-3)
    # c puts the crossing of the peeling front and c (N^2 V t)^(1/4) at the measured t_x
    c = float(cross["fig35_N8.h5"]["c"])
    R_s = c * (8.0 ** 2 * AREA_1D * T_CROSS) ** 0.25
    assert R_s == pytest.approx(front_radius(T_CROSS, 1, EPS, AREA_1D), rel=0.01)


def test_partial_campaign_skips_figures(tmp_path):
    data, out = tmp_path / "camp", tmp_path / "figs"
    data.mkdir()
    campaign(data, parts=("fig35",))
    res = plot(data, "--out", out, "--only", "fig2", "fig3")
    assert res.returncode == 0, res.stderr
    assert "fig2 skipped" in res.stderr
    assert not (out / "fig2.png").exists() and (out / "fig3.pdf").exists()


def test_missing_directory(tmp_path):
    missing = tmp_path / "nowhere"
    res = plot(missing, "--out", tmp_path / "figs")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(missing) in lines[0]
    assert not (tmp_path / "figs").exists()


def test_unreadable_file(tmp_path):
    data = tmp_path / "camp"
    data.mkdir()
    (data / "fig35_N3.h5").write_bytes(b"not an HDF5 file")
    res = plot(data, "--out", tmp_path / "figs")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "fig35_N3.h5" in lines[0] and "Traceback" not in res.stderr
