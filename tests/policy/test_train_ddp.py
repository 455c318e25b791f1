"""Training with two processes under torchrun (DDP over gloo on the CPU): the replicas stay in
step, rank 0 alone writes (one progress stream, one checkpoint), and the checkpoint loads."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from policy.inference import Policy


def test_two_processes_train_one_run_that_rank_0_alone_writes(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2"]
    cmd += ["-m", "studio.cli", "train", "synthetic:2", "--preset", "tiny", "--variant", "rgbt"]
    cmd += ["--steps", "4", "--out", str(out), "--device", "cpu"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]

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
