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
