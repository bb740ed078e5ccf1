"""Fault injection on the main job's path (the batched Metropolis ensemble, options/n8.opts):
kill -9 at random instants, including inside the checkpoint write, then restart; corrupt
the checkpoint at random bytes, then restart. Every outcome must be the uninterrupted run
bit for bit, or (corruptions only) a one-line refusal: a silently different result fails."""

import os
import shutil
import signal
import subprocess
import sys
import time

import h5py
import numpy as np

from conftest import BIN, ROOT, run_cli

RUN = ["-options_file", ROOT / "options/n8.opts", "-da_grid_x", 41, "-blister_realizations", 4,
       "-blister_batch", 2, "-blister_t_end", 5e-5, "-blister_nsave", 6, "-blister_save",
       "linear", "-blister_quiet", "-blister_checkpoint_steps", 50]
KEYS = ("R", "H", "mass", "rejections", "h_mean")


def ensemble(path):
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "finished"
        return {key: f["ensemble"][key][()] for key in KEYS}


def same(a, b):
    return all(np.array_equal(a[key], b[key]) for key in KEYS)


def restart_to_the_end(ck, out):
    """Continue from the checkpoint if the killed run left one, else start afresh."""
    extra = ["-blister_restart", ck] if ck.exists() else []
    return run_cli(*RUN, "-blister_checkpoint", ck, *extra, "-blister_output", out)


def test_kill_at_random_instants_and_corrupt_checkpoints(tmp_path):
    rng = np.random.default_rng(2026)
    ref_out = tmp_path / "ref.h5"
    started = time.monotonic()
    r = run_cli(*RUN, "-blister_checkpoint", tmp_path / "ref.ckpt", "-blister_output", ref_out)
    assert r.returncode == 0, r.stderr
    wall = time.monotonic() - started
    reference = ensemble(ref_out)
    env = dict(os.environ, PATH=f"{BIN}:{os.environ.get('PATH', '')}")
    counts = dict(kills=0, in_write=0, restarts=0, fresh=0, corruptions=0, refusals=0,
                  bitwise=0, silent=0)
    for trial in range(20):
        out, ck = tmp_path / f"k{trial}.h5", tmp_path / f"k{trial}.ckpt"
        proc = subprocess.Popen([sys.executable, "-m", "tsblister", *map(str, RUN),
                                 "-blister_checkpoint", ck, "-blister_output", out],
                                cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        tmp = ck.with_name(ck.name + ".tmp")
        if trial % 4 == 3:  # inside a checkpoint write: as soon as its temporary file appears
            deadline = time.monotonic() + 3 * wall
            while not tmp.exists() and proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.0005)
        else:
            time.sleep(rng.uniform(0.2, 1.0) * wall)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        counts["kills"] += 1
        counts["in_write"] += tmp.exists()
        counts["restarts" if ck.exists() else "fresh"] += 1
        r = restart_to_the_end(ck, out)
        assert r.returncode == 0, (trial, r.stderr)
        if same(ensemble(out), reference):
            counts["bitwise"] += 1
        else:
            counts["silent"] += 1
    # a checkpoint from the middle of the run, corrupted at random bytes
    out, ck = tmp_path / "c.h5", tmp_path / "c.ckpt"
    r = run_cli(*RUN, "-blister_checkpoint", ck, "-blister_stop_at", 3e-5, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    good_ck, good_out = ck.read_bytes(), out.read_bytes()
    for offset in rng.integers(0, len(good_ck), 20):
        bad = bytearray(good_ck)
        bad[offset] ^= 0xFF
        ck.write_bytes(bytes(bad))
        out.write_bytes(good_out)
        counts["corruptions"] += 1
        r = run_cli(*RUN, "-blister_checkpoint", tmp_path / "c2.ckpt", "-blister_restart", ck,
                    "-blister_output", out)
        if r.returncode == 2:
            assert len(r.stderr.strip().splitlines()) == 1, r.stderr
            assert out.read_bytes() == good_out  # refused: the output is untouched
            counts["refusals"] += 1
        else:
            assert r.returncode == 0, (int(offset), r.stderr)
            if same(ensemble(out), reference):
                counts["bitwise"] += 1
            else:
                counts["silent"] += 1
    print("\nfault injection:", counts)
    shutil.rmtree(tmp_path, ignore_errors=True)
    assert counts["silent"] == 0
    assert counts["kills"] == 20 and counts["corruptions"] == 20
    assert counts["restarts"] > 0 and counts["in_write"] > 0
