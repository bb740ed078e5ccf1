"""Checkpoints and restarts: exact continuation, kills, signals, and refused checkpoints."""

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from conftest import BIN, ROOT, run_cli

NOISY = ["-options_file", ROOT / "options/n8.opts", "-blister_noise_scheme", "implicit", "-blister_dt", 1e-6,
         "-da_grid_x", 41, "-blister_realizations", 1,
         "-blister_t_end", 4e-4, "-blister_nsave", 8, "-blister_save", "linear", "-blister_quiet",
         "-blister_checkpoint_steps", 25]


def fields(path):
    with h5py.File(path, "r") as f:
        return {k: f[k][()] for k in ("diagnostics/t", "diagnostics/R", "diagnostics/H",
                                       "diagnostics/mass", "snapshots/h", "interventions/limited_faces")}


def assert_same(a, b):
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


@pytest.fixture
def reference(tmp_path):
    out = tmp_path / "ref.h5"
    r = run_cli(*NOISY, "-blister_checkpoint", tmp_path / "ref.ckpt", "-blister_output", out)
    assert r.returncode == 0, r.stderr
    return fields(out)


def test_stop_and_restart_is_bitwise(tmp_path, reference):
    out, ck = tmp_path / "run.h5", tmp_path / "run.ckpt"
    r = run_cli(*NOISY, "-blister_checkpoint", ck, "-blister_stop_at", 2e-4, "-blister_output", out)
    assert r.returncode == 0 and "stopped at t=2.000000e-04" in r.stderr, r.stderr
    assert fields(out)["diagnostics/t"].size == 5  # t = 0 and the saves up to 2e-4
    r = run_cli(*NOISY, "-blister_checkpoint", ck, "-blister_restart", ck, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    assert_same(fields(out), reference)
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "finished" and f.attrs["restarts"] == 1


def _start(args):
    env = dict(os.environ, PATH=f"{BIN}:{os.environ.get('PATH', '')}")
    return subprocess.Popen([sys.executable, "-m", "tsblister", *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_checkpoint(ck, proc, min_step=50, timeout=120):
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        assert proc.poll() is None, "the run ended before it could be stopped"
        if ck.exists():
            try:
                with h5py.File(ck, "r") as f:
                    if f.attrs["step"] >= min_step:
                        return
            except OSError:
                pass
        time.sleep(0.02)
    raise AssertionError("no checkpoint appeared")


def test_sigkill_then_restart_gives_the_uninterrupted_result(tmp_path, reference):
    out, ck = tmp_path / "run.h5", tmp_path / "run.ckpt"
    proc = _start([*NOISY, "-blister_checkpoint", ck, "-blister_output", out])
    _wait_for_checkpoint(ck, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    r = run_cli(*NOISY, "-blister_checkpoint", ck, "-blister_restart", ck, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    assert_same(fields(out), reference)


def test_deterministic_stop_at_half_and_restart_is_bitwise(tmp_path):
    """A run to T and a run to T/2 restarted to T: adaptive BDF, the same bits."""
    args = ["-options_file", ROOT / "options/n0.opts", "-blister_t_end", 1e-3, "-blister_quiet",
            "-blister_checkpoint_steps", 30]
    ref, out, ck = tmp_path / "ref.h5", tmp_path / "run.h5", tmp_path / "run.ckpt"
    assert run_cli(*args, "-blister_checkpoint", tmp_path / "r.ckpt", "-blister_output",
                   ref).returncode == 0
    r = run_cli(*args, "-blister_checkpoint", ck, "-blister_stop_at", 2e-4, "-blister_output", out)
    assert r.returncode == 0 and "stopped at t=" in r.stderr, r.stderr
    r = run_cli(*args, "-blister_checkpoint", ck, "-blister_restart", ck, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    assert_same(fields(out), fields(ref))


METROPOLIS = ["-options_file", ROOT / "options/n8.opts", "-da_grid_x", 41, "-blister_t_end", 2e-5,
              "-blister_realizations", 1, "-blister_nsave", 5, "-blister_quiet"]


@pytest.mark.parametrize("doubling", [[], ["-blister_dt_doubling_times", 1.2e-6]])
def test_block_midpoint_stop_and_restart_is_bitwise(tmp_path, doubling):
    """The midpoint scheme in blocks, 2D: a run to T and a run stopped at T/2 and restarted
    from its checkpoint are the same bits (the blocks' offsets, uniforms and half-step
    normals are functions of the step, not of the run's history), also past a doubling of
    the step; a restart with another block size, or another doubling time, is refused."""
    args = ["-blister_dim", 2, "-da_grid_x", 13, "-da_grid_y", 13, "-blister_N", 2,
            "-blister_noise_scheme", "midpoint", "-blister_block_size", 4, "-blister_dt", 2e-7,
            "-blister_noise_dt", 4e-7, "-blister_t_end", 4e-6, "-blister_realizations", 2,
            "-blister_nsave", 4, "-blister_save", "linear", "-blister_quiet", *doubling]
    ref, out, ck = tmp_path / "ref.h5", tmp_path / "out.h5", tmp_path / "c.ckpt"
    assert run_cli(*args, "-blister_output", ref).returncode == 0
    r = run_cli(*args, "-blister_checkpoint", ck, "-blister_stop_at", 2e-6, "-blister_output", out)
    assert r.returncode == 0 and "stopped at t=" in r.stderr, r.stderr
    for change, needle in ((["-blister_block_size", 3], "block_size"),
                           (["-blister_dt_doubling_times", 8e-7], "dt_doubling_times")):
        r = run_cli(*args, *change, "-blister_restart", ck, "-blister_output", tmp_path / "o.h5")
        assert r.returncode == 2 and needle in r.stderr, r.stderr
    r = run_cli(*args, "-blister_checkpoint", ck, "-blister_restart", ck, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    with h5py.File(ref, "r") as a, h5py.File(out, "r") as b:
        for key in ("ensemble/R", "ensemble/H", "ensemble/moves", "snapshots/h"):
            np.testing.assert_array_equal(b[key][()], a[key][()], err_msg=key)


def test_a_checkpoint_older_than_an_option_reads_it_as_its_default(tmp_path):
    """A checkpoint without -blister_dt_doubling_times in its identity (written before the
    option existed: here its attribute is deleted and the file resealed) restarts a run
    that leaves the option at its default, bitwise, and refuses one that sets it."""
    from tsblister.checkpoint import seal_and_replace
    args = METROPOLIS  # n8.opts: the batched midpoint scheme, dt 2.5e-7 on the path of 1e-6
    ref, out, ck = tmp_path / "ref.h5", tmp_path / "out.h5", tmp_path / "c.ckpt"
    assert run_cli(*args, "-blister_output", ref).returncode == 0
    r = run_cli(*args, "-blister_checkpoint", ck, "-blister_stop_at", 1e-5, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    with h5py.File(ck, "r+") as f:
        del f["identity"].attrs["dt_doubling_times"]
    old = tmp_path / "old.ckpt"
    seal_and_replace(ck, old)
    r = run_cli(*args, "-blister_dt_doubling_times", 1.2e-5, "-blister_restart", old,
                "-blister_output", tmp_path / "o.h5")
    assert r.returncode == 2 and "dt_doubling_times" in r.stderr, r.stderr
    r = run_cli(*args, "-blister_restart", old, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    assert_same(fields(out), fields(ref))


def test_a_checkpoint_older_than_r_excess_and_the_moves_fills_them_with_nan(tmp_path):
    """A checkpoint whose rows lack R_excess and the moves (written before they were
    recorded: here deleted and the file resealed) restarts the run: the saves it holds get
    NaN for them, the later saves their values, and everything else is the uninterrupted
    run's, bit for bit."""
    from tsblister.checkpoint import seal_and_replace
    args = METROPOLIS
    ref, out, ck = tmp_path / "ref.h5", tmp_path / "out.h5", tmp_path / "c.ckpt"
    assert run_cli(*args, "-blister_output", ref).returncode == 0
    r = run_cli(*args, "-blister_checkpoint", ck, "-blister_stop_at", 1e-5, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    with h5py.File(ck, "r+") as f:
        parts = [k for k in f if k.startswith("part")]
        assert parts
        for name in parts:
            del f[name]["rows"]["R_excess"], f[name]["rows"]["moves"]
    old = tmp_path / "old.ckpt"
    seal_and_replace(ck, old)
    r = run_cli(*args, "-blister_restart", old, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    assert_same(fields(out), fields(ref))
    with h5py.File(ref, "r") as a, h5py.File(out, "r") as b:
        t = a["diagnostics/t"][()]
        held = t <= 1e-5 * (1 + 1e-12)
        assert 1 < held.sum() < t.size
        for key in ("diagnostics/R_excess", "interventions/moves"):
            old_rows, new_rows = b[key][()], a[key][()]
            assert np.isnan(old_rows[held]).all(), key
            np.testing.assert_array_equal(old_rows[~held], new_rows[~held], err_msg=key)
            assert np.isfinite(new_rows).all(), key


@pytest.mark.parametrize("model", ["deterministic", "noisy", "midpoint", "metropolis",
                                   "blocks"])
def test_wall_clock_checkpoints_do_not_change_the_run(tmp_path, reference, model):
    """A run that checkpoints at every step end the clock allows (-blister_checkpoint_seconds
    1e-9) is bitwise the run without any checkpoint: deterministic runs restart their BDF
    history on the step schedule, written or not, and the clock does not write them; the
    noisy schemes keep no history."""
    args = {"deterministic": ["-options_file", ROOT / "options/n0.opts", "-blister_t_end", 3e-4,
                              "-blister_quiet", "-blister_checkpoint_steps", 30],
            "noisy": NOISY, "midpoint": METROPOLIS,
            "metropolis": METROPOLIS + ["-blister_noise_scheme", "metropolis",
                                        "-blister_dt", 3.125e-8],
            "blocks": METROPOLIS + ["-blister_block_size", 10]}[model]
    plain, clocked = tmp_path / "plain.h5", tmp_path / "clocked.h5"
    assert run_cli(*args, "-blister_output", plain).returncode == 0
    r = run_cli(*args, "-blister_checkpoint", tmp_path / "c.ckpt", "-blister_checkpoint_seconds",
                1e-9, "-blister_output", clocked)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "c.ckpt").exists()
    assert_same(fields(clocked), fields(plain))
    if model == "noisy":
        assert_same(fields(plain), reference)


@pytest.mark.parametrize("how", ["SIGKILL", "SIGTERM"])
def test_deterministic_kill_and_restart_is_bitwise(tmp_path, how):
    """Adaptive BDF: a checkpoint restarts the history, in both runs at the same steps. A
    SIGTERM keeps the last regular checkpoint (exit 3) instead of writing one at a step
    where the uninterrupted run did not restart. (With direct solves: a kept preconditioner,
    the 2D default, is rebuilt by the restarted run at other iterations, and the runs then
    agree to the Newton tolerance only.)"""
    args = ["-options_file", ROOT / "options/n0_2d.opts", "-da_grid_x", 31, "-da_grid_y", 31,
            "-blister_t_end", 1e-3, "-blister_nsave", 10, "-blister_quiet",
            "-blister_checkpoint_steps", 10, "-options_file", ROOT / "options/stack_lu.opts"]
    ref = tmp_path / "ref.h5"
    r = run_cli(*args, "-blister_checkpoint", tmp_path / "ref.ckpt", "-blister_output", ref)
    assert r.returncode == 0, r.stderr
    out, ck = tmp_path / "run.h5", tmp_path / "run.ckpt"
    proc = _start([*args, "-blister_checkpoint", ck, "-blister_output", out])
    _wait_for_checkpoint(ck, proc, min_step=40)
    proc.send_signal(getattr(signal, how))
    _, err = proc.communicate(timeout=60)
    if how == "SIGTERM":
        assert proc.returncode == 3 and "(signal 15" in err, err
    r = run_cli(*args, "-blister_checkpoint", ck, "-blister_restart", ck, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    assert_same({k: v for k, v in fields(out).items() if "limited" not in k},
                {k: v for k, v in fields(ref).items() if "limited" not in k})


def test_sigterm_writes_a_checkpoint_and_exits_nonzero(tmp_path, reference):
    out, ck = tmp_path / "run.h5", tmp_path / "run.ckpt"
    proc = _start([*NOISY, "-blister_checkpoint", ck, "-blister_output", out])
    _wait_for_checkpoint(ck, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 3 and "(signal 15)" in err, err
    with h5py.File(out, "r") as f:
        assert f.attrs["status"].startswith("interrupted")
    r = run_cli(*NOISY, "-blister_checkpoint", ck, "-blister_restart", ck, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    assert_same(fields(out), reference)


@pytest.mark.parametrize("change, needle", [
    (["-blister_N", 7], "-blister_N is 7.0 here but 8.0 in the checkpoint"),
    (["-da_grid_x", 51], "-da_grid_x/-da_grid_y is [51] here but [41] in the checkpoint"),
    (["-blister_seed", 3], "-blister_seed is 3 here but 2018 in the checkpoint"),
])
def test_mismatched_checkpoint_is_refused(tmp_path, change, needle):
    out, ck = tmp_path / "run.h5", tmp_path / "run.ckpt"
    r = run_cli(*NOISY, "-blister_checkpoint", ck, "-blister_stop_at", 1e-4, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    before = (out.read_bytes(), ck.read_bytes())
    r = run_cli(*NOISY, *change, "-blister_checkpoint", ck, "-blister_restart", ck,
                "-blister_output", out)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [f"tsblister: error: -blister_restart: '{ck}': {needle}"]
    assert (out.read_bytes(), ck.read_bytes()) == before


def test_truncated_corrupt_or_foreign_checkpoint_is_refused(tmp_path):
    out, ck = tmp_path / "run.h5", tmp_path / "run.ckpt"
    r = run_cli(*NOISY, "-blister_checkpoint", ck, "-blister_stop_at", 1e-4, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    data = ck.read_bytes()
    bad = {"truncated": data[: len(data) // 2], "garbage": b"\x00" * 4096}
    for name, content in bad.items():
        p = tmp_path / f"{name}.ckpt"
        p.write_bytes(content)
        r = run_cli(*NOISY, "-blister_restart", p, "-blister_output", out)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert f"'{p}'" in r.stderr and "Traceback" not in r.stderr
    flipped = tmp_path / "flipped.ckpt"
    flipped.write_bytes(data[:-100] + bytes([data[-100] ^ 1]) + data[-99:])
    r = run_cli(*NOISY, "-blister_restart", flipped, "-blister_output", out)
    assert r.returncode == 2 and "corrupt (its SHA-256 does not match" in r.stderr, r.stderr
    from tsblister.checkpoint import seal_and_replace

    old, tmp = tmp_path / "old.ckpt", tmp_path / "old.ckpt.tmp"
    tmp.write_bytes(data)
    with h5py.File(tmp, "r+") as f:
        f.attrs["tsblister_version"] = "0.0.1"
    seal_and_replace(str(tmp), str(old))  # a sound file of another version
    r = run_cli(*NOISY, "-blister_restart", old, "-blister_output", out)
    assert r.returncode == 2 and "written by tsblister 0.0.1" in r.stderr, r.stderr


@pytest.mark.mpi
def test_restart_on_another_rank_count_agrees_to_solver_tolerance(tmp_path, reference):
    out, ck = tmp_path / "run.h5", tmp_path / "run.ckpt"
    r = run_cli(*NOISY, "-blister_checkpoint", ck, "-blister_stop_at", 2e-4, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    r = run_cli(*NOISY, "-blister_checkpoint", ck, "-blister_restart", ck, "-blister_output", out,
                ranks=2)
    assert r.returncode == 0, r.stderr
    got = fields(out)
    np.testing.assert_array_equal(got["diagnostics/t"], reference["diagnostics/t"])
    np.testing.assert_allclose(got["snapshots/h"], reference["snapshots/h"], rtol=0, atol=1e-8)
