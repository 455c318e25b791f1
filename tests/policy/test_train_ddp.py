"""Training with two processes under torchrun (DDP over gloo on the CPU): the replicas stay in
step, rank 0 alone writes (one progress stream, one checkpoint), and the checkpoint loads; the
Train tab's launcher (`studio.app.training.TrainingRun`) runs the same with two processes,
follows rank 0's JSON lines and cancels part-way, every rank stopping at the same step.

Both tests are in this file so that they never run at once on two pytest workers: each
`torchrun --standalone` picks a free port for its rendezvous, and two picking at once can
collide."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

from policy.inference import Policy, checkpoint_paths
from studio.app.training import TrainingRun


def test_two_processes_train_one_run_that_rank_0_alone_writes(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2"]
    cmd += ["-m", "studio.cli", "train", "synthetic:2", "--preset", "tiny", "--variant", "rgbt"]
    cmd += ["--steps", "4", "--out", str(out), "--device", "cpu"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, (done.stdout[-1500:], done.stderr[-3000:])

    printed = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    logged = [json.loads(line) for line in (out / "progress.jsonl").read_text().splitlines()]
    assert printed == logged  # each event once: rank 1 neither prints nor writes
    events = [e["event"] for e in logged]
    assert events == ["start", "step", "checkpoint", "done"]
    assert logged[0]["world_size"] == 2
    assert logged[-1]["replica_spread"] == 0.0  # DDP applied the same averaged gradients
    assert [p.name for p in (out / "checkpoints").iterdir()] == ["step_0000004.pt"]
    assert sorted(p.name for p in out.iterdir()) == ["checkpoints", "config.json", "progress.jsonl"]

    policy = Policy.load(out, variant="rgbt")
    assert policy.config.train.steps == 4


def test_a_two_process_run_is_followed_and_cancelled_at_one_step(tmp_path):
    run = TrainingRun(
        "synthetic:2",  # type: ignore[arg-type]
        tmp_path / "run",
        variant="rgbt",
        preset="tiny",
        steps=100_000,
        processes=2,
    )
    try:
        deadline = time.monotonic() + 120
        while run.snapshot().step < 10 and time.monotonic() < deadline and not run.finished:
            time.sleep(0.1)
        assert run.snapshot().state == "running", run.snapshot().message
        run.cancel()
        deadline = time.monotonic() + 60
        while not run.finished and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        run.stop()
    progress = run.snapshot()
    assert progress.state == "stopped", progress.message
    assert 10 <= progress.step < 100_000 and progress.losses
    (ckpt,) = checkpoint_paths(tmp_path / "run")[-1:]
    assert ckpt.name == f"step_{progress.step:07d}.pt"  # the step the ranks agreed to stop at
    assert Policy.load(tmp_path / "run", variant="rgbt") is not None
