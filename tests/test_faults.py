"""Fault injection on both kinds of stepper, through the one driver: the batched midpoint
ensemble of options/n8.opts on 2 ranks, and a TS ensemble (the implicit noise scheme) on
1. Kill -9 at random instants, including inside the checkpoint write, then restart;
corrupt the checkpoint at random bytes, then restart. Every outcome must be the
uninterrupted run bit for bit, or (corruptions only) a one-line refusal: a silently
different result fails."""

import os
import shutil
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from conftest import BIN, ROOT, run_cli

COMMON = ["-options_file", ROOT / "options/n8.opts", "-da_grid_x", 41, "-blister_nsave", 6,
          "-blister_save", "linear", "-blister_quiet"]
CASES = {  # name: (options, ranks)
    "batched midpoint, 2 ranks": (COMMON + ["-blister_realizations", 6, "-blister_batch", 2,
                                            "-blister_t_end", 5e-5,
                                            "-blister_checkpoint_steps", 50], 2),
    "TS implicit, 1 rank": (COMMON + ["-blister_noise_scheme", "implicit", "-blister_dt", 1e-6,
                                      "-blister_realizations", 3, "-blister_t_end", 6e-5,
                                      "-blister_checkpoint_steps", 10], 1),
}
KEYS = ("R", "H", "mass", "front", "rejections", "limited_faces", "snes_failures", "h_mean")


def ensemble(path):
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "finished"
        return {key: f["ensemble"][key][()] for key in KEYS}


def same(a, b):
    return all(np.array_equal(a[key], b[key]) for key in KEYS)


def running(ck):
    """Processes whose command line names the checkpoint `ck`."""
    r = subprocess.run(["pgrep", "-f", str(ck)], capture_output=True, text=True)
    return r.stdout.split()


@pytest.mark.parametrize("case", [pytest.param(name, marks=[pytest.mark.mpi] if ranks > 1 else [])
                                  for name, (_, ranks) in CASES.items()])
def test_kill_at_random_instants_and_corrupt_checkpoints(tmp_path, case):
    RUN, ranks = CASES[case]
    launch = [str(BIN / "mpiexec"), "-n", str(ranks)] if ranks > 1 else []
    rng = np.random.default_rng(2026)
    ref_out = tmp_path / "ref.h5"
    started = time.monotonic()

    def run(*args):
        return run_cli(*RUN, *args, ranks=ranks)

    r = run("-blister_checkpoint", tmp_path / "ref.ckpt", "-blister_output", ref_out)
    assert r.returncode == 0, r.stderr
    wall = time.monotonic() - started
    reference = ensemble(ref_out)
    env = dict(os.environ, PATH=f"{BIN}:{os.environ.get('PATH', '')}")
    counts = dict(kills=0, in_write=0, restarts=0, fresh=0, corruptions=0, refusals=0,
                  bitwise=0, silent=0)
    trials = 12
    for trial in range(trials):
        out, ck = tmp_path / f"k{trial}.h5", tmp_path / f"k{trial}.ckpt"
        proc = subprocess.Popen([*launch, sys.executable, "-m", "tsblister", *map(str, RUN),
                                 "-blister_checkpoint", ck, "-blister_output", out],
                                cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)
        tmp = ck.with_name(ck.name + ".tmp")
        if trial % 4 == 3:  # inside a checkpoint write: as soon as its temporary file appears
            deadline = time.monotonic() + 3 * wall
            while not tmp.exists() and proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.0005)
        else:
            time.sleep(rng.uniform(0.2, 1.0) * wall)
        os.killpg(proc.pid, signal.SIGKILL)  # mpiexec and every rank
        proc.wait()
        deadline = time.monotonic() + 10
        while running(ck) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not running(ck), "a rank outlived the kill"
        counts["kills"] += 1
        counts["in_write"] += tmp.exists()
        counts["restarts" if ck.exists() else "fresh"] += 1
        extra = ["-blister_restart", ck] if ck.exists() else []  # else start afresh
        r = run("-blister_checkpoint", ck, *extra, "-blister_output", out)
        assert r.returncode == 0, (trial, r.stderr)
        if same(ensemble(out), reference):
            counts["bitwise"] += 1
        else:
            counts["silent"] += 1
    # a checkpoint from the middle of the run, corrupted at random bytes
    out, ck = tmp_path / "c.h5", tmp_path / "c.ckpt"
    r = run("-blister_checkpoint", ck, "-blister_stop_at", 3e-5, "-blister_output", out)
    assert r.returncode == 0, r.stderr
    good_ck, good_out = ck.read_bytes(), out.read_bytes()
    for offset in rng.integers(0, len(good_ck), trials):
        bad = bytearray(good_ck)
        bad[offset] ^= 0xFF
        ck.write_bytes(bytes(bad))
        out.write_bytes(good_out)
        counts["corruptions"] += 1
        r = run("-blister_checkpoint", tmp_path / "c2.ckpt", "-blister_restart", ck,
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
    print(f"\nfault injection, {case}:", counts)
    shutil.rmtree(tmp_path, ignore_errors=True)
    assert counts["silent"] == 0
    assert counts["kills"] == trials and counts["corruptions"] == trials
    assert counts["restarts"] > 0 and counts["in_write"] > 0
