"""jobs/: the Slurm template is valid bash and its command line runs locally."""

import os
import subprocess

import h5py
import pytest

from conftest import BIN, ROOT


def test_slurm_template_syntax():
    subprocess.run(["bash", "-n", ROOT / "jobs/slurm.sbatch"], check=True)


@pytest.mark.mpi
def test_slurm_template_runs_locally_and_restarts(tmp_path):
    out = tmp_path / "run.h5"
    env = dict(os.environ, PATH=f"{BIN}:{os.environ['PATH']}", OPTIONS="options/n8.opts",
               OUTPUT=str(out), LAUNCH=f"{BIN}/mpiexec -n 2")
    env.pop("SLURM_JOB_ID", None)
    args = ["-da_grid_x", "41", "-blister_realizations", "1", "-blister_t_end", "1e-4",
            "-blister_quiet", "-blister_checkpoint_steps", "20"]
    cmd = ["bash", str(ROOT / "jobs/slurm.sbatch"), *args]
    r = subprocess.run(cmd + ["-blister_stop_at", "5e-5"], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "run.h5.ckpt").exists()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)  # finds the checkpoint
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "finished" and f.attrs["restarts"] == 1
        assert f.attrs["mpi_ranks"] == 2


@pytest.mark.mpi
def test_quick_campaign_makes_every_figure_and_the_table(tmp_path):
    """jobs/reproduce.sh --quick: both campaigns (small), the four figures and the table."""
    env = dict(os.environ, PATH=f"{BIN}:{os.environ['PATH']}", OUT=str(tmp_path),
               PYTHON=str(BIN / "python"), LAUNCH=f"{BIN}/mpiexec -n 2")
    r = subprocess.run(["bash", str(ROOT / "jobs/reproduce.sh"), "--quick"], env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    for n in (2, 3, 4, 5):
        for ext in ("png", "pdf"):
            assert (tmp_path / "figures" / f"fig{n}.{ext}").stat().st_size > 0
    table = (tmp_path / "table.md").read_text()
    for name in ("fig2_N0", "fig2_N1", "fig35_N0", "fig35_N2.5", "fig35_N8"):
        assert f"{name}.h5" in table
    assert "reproduce:" in r.stdout and "s in all" in r.stdout


def test_campaign_refuses_unknown_arguments():
    r = subprocess.run(["bash", str(ROOT / "jobs/fig35.sh"), "--fast"], capture_output=True,
                       text=True)
    assert r.returncode == 2 and "unknown argument '--fast'" in r.stderr


def test_campaign_refuses_a_grid_without_a_measured_dt(tmp_path):
    env = dict(os.environ, DX="0.1", OUT=str(tmp_path))
    r = subprocess.run(["bash", str(ROOT / "jobs/fig35.sh")], env=env, capture_output=True,
                       text=True)
    assert r.returncode == 2 and "DX=0.1 has no measured dt" in r.stderr
    assert not list(tmp_path.iterdir())  # nothing run
