"""A run directory belongs to one run; failures, interrupts and killed saves leave it clean."""

import os
import signal
import subprocess
import sys
import time

import pytest

from formation.runs.checkpoint import load_checkpoint
from formation.runs.rundir import RunDirError, claim_run_dir, release_run_dir
from tests.test_train import ROOT, TINY, run_train

ENV = {"RL_WARNINGS": "False", "PATH": "", "WANDB_MODE": "offline"}


def start_train(*overrides):
    return subprocess.Popen([sys.executable, "train.py", *overrides], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV)


def wait_for(path, timeout=120):
    deadline = time.time() + timeout
    while not path.exists() and time.time() < deadline:
        time.sleep(0.1)
    assert path.exists(), f"{path} did not appear"


def test_a_second_run_in_the_same_directory_is_refused(tmp_path):
    first = start_train(*TINY, "run.total_frames=10000000", "logger=none", f"hydra.run.dir={tmp_path}")
    try:
        wait_for(tmp_path / "checkpoints" / "best.pt")  # the first run is training
        hydra_record = (tmp_path / ".hydra" / "config.yaml").read_text()
        second = run_train(*TINY, "run.total_frames=400", "seed=7", f"hydra.run.dir={tmp_path}", check=False)
        assert second.returncode != 0 and "Traceback" not in second.stderr
        assert f"error: run directory {tmp_path} is in use by process {first.pid} on" in second.stderr
        assert (tmp_path / ".hydra" / "config.yaml").read_text() == hydra_record  # the owner's record is intact
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=120)
    assert first.returncode == 130
    assert load_checkpoint(tmp_path / "checkpoints" / "last.pt")["config"]["seed"] == 0


def test_a_dead_owners_lock_is_taken_over(tmp_path):
    # a process that locked the directory and was killed: the kernel dropped its lock
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"from formation.runs.rundir import claim_run_dir; claim_run_dir({str(tmp_path)!r}); "
            "import time; print('locked', flush=True); time.sleep(60)",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout.readline().strip() == "locked"
    with pytest.raises(RunDirError, match=f"is in use by process {holder.pid}"):
        claim_run_dir(tmp_path)
    holder.kill()
    holder.wait()
    holder.stdout.close()
    assert f"process {holder.pid}" in claim_run_dir(tmp_path)  # the stale owner's line is returned
    release_run_dir(tmp_path)
    assert claim_run_dir(tmp_path) is None  # released cleanly: no stale owner
    release_run_dir(tmp_path)


def test_an_unwritable_directory_is_named(tmp_path):
    # (a new hydra.run.dir that cannot be created fails inside Hydra, before train.py runs)
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    with pytest.raises(RunDirError, match=f"{blocker}/run is not writable"):
        claim_run_dir(blocker / "run")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_a_read_only_run_directory_stops_before_work(tmp_path):
    run_train(*TINY, "run.total_frames=200", f"hydra.run.dir={tmp_path}/run")
    (tmp_path / "run" / "checkpoints").chmod(0o500)
    try:
        proc = run_train(f"resume={tmp_path}/run", "run.total_frames=400", f"hydra.run.dir={tmp_path}/x", check=False)
    finally:
        (tmp_path / "run" / "checkpoints").chmod(0o700)
    assert proc.returncode != 0 and f"{tmp_path}/run/checkpoints is not writable" in proc.stderr


def test_a_killed_saves_temporary_file_is_removed(tmp_path):
    run_train(*TINY, "run.total_frames=200", f"hydra.run.dir={tmp_path}")
    orphan = tmp_path / "checkpoints" / ".last.pt.abc123.tmp"
    orphan.write_bytes(b"half a checkpoint")
    run_train(f"resume={tmp_path}", "run.total_frames=400", f"hydra.run.dir={tmp_path}/ignored")
    assert not orphan.exists()
    assert not (tmp_path / "ignored").exists()  # the resume's own Hydra folder held only a log
    assert load_checkpoint(tmp_path / "checkpoints" / "last.pt")["counters"]["frames"] == 400


def test_a_failed_run_leaves_no_directory(tmp_path):
    proc = run_train("env.num_envs=0", f"hydra.run.dir={tmp_path}/run", check=False)
    assert proc.returncode != 0 and "env.num_envs must be >= 1" in proc.stderr
    assert not (tmp_path / "run").exists()


def test_an_interrupt_during_start_up_is_one_line_and_exit_130(tmp_path):
    proc = start_train(*TINY, "run.total_frames=400", f"hydra.run.dir={tmp_path}")
    time.sleep(0.5)  # importing torch and hydra: long before any training
    proc.send_signal(signal.SIGINT)
    output, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, output[-2000:]
    assert "Traceback" not in output and "SIGINT during start-up: stopped before training, no checkpoint written" in output
    assert not (tmp_path / "checkpoints").exists()


@pytest.mark.parametrize("script, key", [("train.py", "hydra.run.dir"), ("evaluate.py", "hydra.sweep.dir")])
def test_an_output_dir_that_is_a_file_is_one_line(tmp_path, script, key):
    file = tmp_path / "a_file"
    file.write_text("mine")
    proc = subprocess.run([sys.executable, script, f"{key}={file}"], cwd=ROOT, capture_output=True, text=True, env=ENV, timeout=120)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert f"error: {key} = {file} is a file, not a directory" in proc.stderr
    assert file.read_text() == "mine" and list(tmp_path.iterdir()) == [file]
