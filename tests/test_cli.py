"""The command line: bad input gets one line and no file; a good run writes the file."""

import h5py
import numpy as np
import pytest

from conftest import ROOT, run_cli

SHORT = ["-da_grid_x", 41, "-blister_t_end", 1e-5, "-blister_nsave", 4, "-blister_quiet"]


@pytest.mark.parametrize("args, needle", [
    (["-blister_eps", "0"], "-blister_eps: must be > 0"),
    (["-blister_eps", "-1"], "-blister_eps: must be > 0"),
    (["-blister_L", "0"], "-blister_L: must be > 0"),
    (["-blister_dim", "3"], "-blister_dim: must be 1 or 2"),
    (["-da_grid_x", "4"], "-da_grid_x: at least 5 nodes"),
    (["-blister_t_end", "-1"], "-blister_t_end: must be > 0"),
    (["-blister_epz", "0.1"], "unknown option -blister_epz (did you mean -blister_eps?)"),
    (["-blister_eps", "abc"], "-blister_eps: expected a number, got 'abc'"),
    (["-blister_mobility", "harmonic"], "-blister_mobility: expected one of"),
    (["-options_file", "no/such.opts"], "-options_file: cannot read 'no/such.opts'"),
    (["-ts_max_time", "1e-7", "-blister_t_end", "1e-6"], "-ts_max_time 1e-7 and -blister_t_end"),
    (["-blister_dim", "2", "-da_grid_x", "11", "-da_grid_y", "11", "-blister_t_end", "1e-9",
      "-options_file", ROOT / "options/stack_mg.opts", "-pc_mg_levels", "4"],
     "-pc_mg_levels 4: 11 nodes per side do not halve 3 times"),
    (["-da_grid_x", "100", "-options_file", ROOT / "options/stack_mg.opts"],
     "-pc_type mg: 100 nodes do not halve even once"),
    (["-blister_jacobian", "fd", "-blister_jacobian_pattern", "exact"],
     "-blister_jacobian_pattern exact: needs -blister_jacobian analytic"),
    (["-options_file", ROOT / "options/n8.opts", "-blister_batch", "0"],
     "-blister_batch: must be >= 1"),  # and not PETSc's list of the file's unused options
    (["-blister_contour", "1"], "-blister_contour: must be > 1"),
    (["-blister_N", "1", "-blister_dt", "1e-7", "-blister_dt_doubling_times", "3e-7"],
     "-blister_dt_doubling_times: 3e-07 is not a multiple of the step it starts"),
    (["-blister_N", "1", "-blister_dt", "1e-7", "-blister_dt_doubling_times", "4e-7"],
     "exceeds the Brownian path's interval 1e-07: give -blister_noise_dt of at least 2e-07"),
    (["-blister_N", "1", "-blister_dt_doubling_times", "2e-6,1e-6"],
     "-blister_dt_doubling_times: must be positive and increasing"),
    (["-blister_N", "1", "-blister_noise_scheme", "ts_midpoint", "-blister_dt_doubling_times",
      "2e-8"], "-blister_dt_doubling_times: only the batched schemes"),
])
def test_bad_input_one_line_no_file(tmp_path, args, needle):
    out = tmp_path / "out.h5"
    r = run_cli(*args, "-blister_output", out)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert not r.stdout.strip(), r.stdout
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_output_in_missing_folder(tmp_path):
    out = tmp_path / "missing" / "out.h5"
    r = run_cli("-blister_output", out)
    assert r.returncode == 2
    assert r.stderr.strip().startswith("tsblister: error: -blister_output: folder")
    assert not out.parent.exists()


def test_bad_input_does_not_overwrite(tmp_path):
    out = tmp_path / "out.h5"
    out.write_bytes(b"precious")
    r = run_cli("-blister_eps", "0", "-blister_output", out)
    assert r.returncode == 2
    assert out.read_bytes() == b"precious"


def test_console_command_is_python_m_tsblister():
    import subprocess

    from conftest import BIN
    r = subprocess.run([BIN / "tsblister", "-blister_eps", "0"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("tsblister: error: -blister_eps")


def test_help_lists_every_option_with_default():
    from tsblister.options import OPTIONS
    r = run_cli("-help")
    assert r.returncode == 0, r.stderr
    for o in OPTIONS:
        assert f"{o.flag} <{o.default_text}>" in r.stdout
    assert "-ts_type" in r.stdout  # PETSc's own help follows


def test_output_file_layout(tmp_path):
    out = tmp_path / "run.h5"
    r = run_cli("-options_file", ROOT / "options/n0.opts", *SHORT, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        d = f["diagnostics"]
        nt = d["t"].shape[0]
        assert nt == 5  # t = 0 and 4 save times
        for name in ("mass", "H", "R", "X", "R_domain", "R_excess", "front", "wall_gap",
                     "film_rms", "pieces"):
            assert d[name].shape == (nt,)
        np.testing.assert_allclose(d["t"][-1], 1e-5)
        assert f["snapshots/h"].shape == (nt, 41)
        assert f.attrs["status"] == "finished"
        assert "-blister_t_end 1e-05" in f.attrs["options"]
        assert f.attrs["petsc_version"] == "3.26.1"
        assert f["parameters"].attrs["eps"] == 0.01
        h0 = f["snapshots/h"][0]
        x = f["grid/x"][:]
        np.testing.assert_allclose(h0, 0.01 + 1 - np.tanh(50 * x ** 2))


def test_output_file_layout_2d(tmp_path):
    out = tmp_path / "run2d.h5"
    r = run_cli("-options_file", ROOT / "options/n0_2d.opts", "-da_grid_x", 21, "-da_grid_y", 17,
                "-blister_t_end", 1e-6, "-blister_nsave", 2, "-blister_quiet", "-blister_output", out)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        assert f["diagnostics/X"].shape == (3, 2)
        assert f["snapshots/h"].shape == (3, 17, 21)
        h0 = f["snapshots/h"][0]
        x, y = f["grid/x"][:], f["grid/y"][:]
        np.testing.assert_allclose(h0, 0.01 + 1 - np.tanh(50 * (x[None, :] ** 2 + y[:, None] ** 2)))
    check_xdmf(out, 3, 17, 21)


def check_xdmf(path, ns, ny, nx):
    """The XDMF beside a 2D output: every HDF5 dataset it names exists with the shape it
    declares, the grids are 2DRectMesh of (ny, nx), one per snapshot time, and each
    hyperslab picks its own snapshot."""
    import xml.etree.ElementTree as ET

    tree = ET.parse(path.with_suffix(".xmf"))
    grids = tree.getroot().find("Domain/Grid").findall("Grid")
    with h5py.File(path, "r") as f:
        times = f["snapshots/t"][:]
        assert len(grids) == ns == times.size
        for k, grid in enumerate(grids):
            assert float(grid.find("Time").get("Value")) == times[k]
            assert grid.find("Topology").get("Dimensions") == f"{ny} {nx}"
            for item in grid.iter("DataItem"):
                if item.get("Format") != "HDF":
                    continue
                name, dataset = item.text.split(":")
                assert name == path.name and dataset.lstrip("/") in f
                dims = tuple(int(v) for v in item.get("Dimensions").split())
                assert f[dataset].shape == dims
            slab = grid.find("Attribute/DataItem/DataItem").text.split()
            assert slab[0] == str(k) and slab[-2:] == [str(ny), str(nx)]


def test_exit_statuses_say_what_happened(tmp_path):
    """0 finished; 4 the run cannot go on (here: -ts_max_steps ends it before t_end), with
    one line and the output kept; -help documents the statuses."""
    out = tmp_path / "out.h5"
    r = run_cli(*SHORT, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    r = run_cli(*SHORT, "-ts_max_steps", 3, "-blister_output", out)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 4 and len(lines) == 1 and "cannot go on" in lines[0], r.stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["status"].startswith("stopped")
    help_text = run_cli("-help").stdout
    assert "3 stopped by a signal (resumable" in help_text and "4 the run cannot go on" in help_text


def test_ts_max_time_is_the_final_time(tmp_path):
    out = tmp_path / "out.h5"
    r = run_cli("-da_grid_x", 41, "-blister_nsave", 4, "-blister_quiet", "-ts_max_time", 2e-6,
                "-blister_output", out)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        assert f["diagnostics/t"][-1] == pytest.approx(2e-6) and f.attrs["status"] == "finished"


def test_solver_and_hook_errors_end_in_one_line(tmp_path):
    """An error inside PETSc's solve (here a Python preconditioner's bad option) stops the
    run with one line naming it and status 4, never a traceback."""
    r = run_cli("-options_file", ROOT / "options/stack_pyamg.opts", *SHORT, "-pc_pyamg_method",
                "xx", "-blister_output", tmp_path / "out.h5")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 4 and len(lines) == 1, r.stderr
    assert "-pc_pyamg_method xx: expected sa or rootnode" in lines[0]
    assert "Traceback" not in r.stderr + r.stdout


def test_plot_without_matplotlib_says_so_in_one_line():
    """`python -m tsblister.plot` on an install without the plot extra."""
    import subprocess
    import sys

    code = ("import runpy, sys; sys.modules['matplotlib'] = None; "
            "runpy.run_module('tsblister.plot', run_name='__main__')")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [
        "tsblister.plot: error: needs matplotlib: pip install 'tsblister[plot]'"]


@pytest.mark.parametrize("scheme", [[], ["-blister_N", 8, "-blister_dt", 1e-8,
                                         "-blister_realizations", 3]])
def test_a_blister_near_the_wall_is_said_and_can_fail_the_run(tmp_path, scheme):
    """[-0.3, 0.3]: the initial blister (front 0.21) is within 0.1 of the wall from t = 0.
    The TS run (N = 0) and the batched midpoint ensemble say so in one line and record it;
    with -blister_wall_action fail they stop with status 4."""
    small = ["-blister_L", 0.3, "-da_grid_x", 13, "-blister_t_end", 1e-7, "-blister_nsave", 2,
             "-blister_quiet", *scheme]
    out = tmp_path / "warn.h5"
    r = run_cli(*small, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "came within" in lines[0] and "t=0.0000e+00" in lines[0], r.stderr
    with h5py.File(out, "r") as f:
        assert "came within" in f.attrs["wall_contact"]
        assert f["diagnostics/wall_gap"][0] == pytest.approx(0.3 - 0.2, abs=1e-12)
    r = run_cli(*small, "-blister_wall_action", "fail", "-blister_output", tmp_path / "fail.h5")
    assert r.returncode == 4
    assert len(r.stderr.strip().splitlines()) == 1 and "wall_action fail" in r.stderr
    r = run_cli(*small, "-blister_wall_gap", 0, "-blister_output", tmp_path / "off.h5")
    assert r.returncode == 0 and not r.stderr.strip()
