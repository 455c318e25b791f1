"""The sweep and scripted collection on a real local Ray cluster (two CPUs): the same records and
report as the local path for the same seeds, a worker killed mid-trial retried with its trial
written once, episodes adopted into the dataset in order, and the `--ray` option's errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch

ray = pytest.importorskip("ray")

from recorder import Dataset  # noqa: E402
from studio.cli import main  # noqa: E402
from studio.cluster.ray_pool import QUIET, WORKER_ENV  # noqa: E402
from studio.eval.cells import summarise  # noqa: E402
from studio.eval.sweep import (  # noqa: E402
    TRIALS_FILE,
    discover_runs,
    oracle_run,
    plan,
    read_trials,
    run_sweep,
)

torch.set_num_threads(1)
SMOKE_S = 0.1  # closed-loop limit of a learned run's trial: one policy tick


@pytest.fixture(scope="module")
def cluster():
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        object_store_memory=256 * 1024**2,
        runtime_env={"env_vars": WORKER_ENV},
        **QUIET,
    )
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def runs(tiny_runs):
    return tiny_runs


def _records(folder: Path) -> list[dict]:
    return sorted(read_trials(folder / TRIALS_FILE).values(), key=lambda r: r["key"])


def test_a_sweep_on_ray_writes_the_records_and_report_of_the_local_path(cluster, runs, tmp_path):
    tasks = plan(
        discover_runs(runs),
        trials=1,
        cases=["buried"],
        lightings=["dim"],
        seed=3,
        time_limit_s=SMOKE_S,
    )
    assert len(tasks) == 4  # two runs, filter off and on
    local = run_sweep(tasks, tmp_path / "local")
    seen: list[str] = []
    on_ray = run_sweep(
        tasks, tmp_path / "ray", ray=True, on_record=lambda r, d, n: seen.append(r["key"])
    )
    assert sorted(seen) == sorted(t.key for t in tasks)  # each once
    assert [r["key"] for r in on_ray] == [t.key for t in tasks]
    assert _records(tmp_path / "ray") == _records(tmp_path / "local")
    assert summarise(on_ray) == summarise(local)

    again = run_sweep(tasks, tmp_path / "ray", ray=True, on_record=lambda *a: seen.append("x"))
    assert "x" not in seen  # resumed: nothing ran twice
    assert [r["key"] for r in again] == [t.key for t in tasks]


def _busy_workers(function: bytes = b"run_trial") -> list[int]:
    """PIDs of Ray workers running `function` now (Ray titles a busy worker `ray::<function>`)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if cmdline.startswith(b"ray::" + function):
            pids.append(int(entry.name))
    return pids


def test_a_worker_killed_mid_trial_is_retried_and_its_trial_appears_once(cluster, tmp_path):
    tasks = plan([oracle_run()], trials=2, cases=["mirror"], lightings=["normal"], seed=11)
    assert len(tasks) == 4
    killed: list[int] = []

    def kill_one(record: dict, done: int, total: int) -> None:
        if killed:
            return
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not killed:
            for pid in _busy_workers():
                os.kill(pid, signal.SIGKILL)  # as a preempted node or the OOM killer would
                killed.append(pid)
                break
            time.sleep(0.05)

    records = run_sweep(tasks, tmp_path / "ray", ray=True, on_record=kill_one)
    assert killed, "no trial was running to kill"
    lines = (tmp_path / "ray" / TRIALS_FILE).read_text().splitlines()
    assert sorted(json.loads(line)["key"] for line in lines) == sorted(t.key for t in tasks)
    local = run_sweep(tasks, tmp_path / "local", jobs=2)
    assert _records(tmp_path / "ray") == _records(tmp_path / "local")
    assert summarise(records) == summarise(local)


def test_collection_on_ray_adopts_the_episodes_in_the_order_asked(cluster, tmp_path, capsys):
    argv = ["collect", "--scenario", "mirror", "--episodes", "3", "--seed", "4", "--no-sensors"]
    assert main([*argv, "--out", str(tmp_path / "local"), "--json"]) == 0
    local = json.loads(capsys.readouterr().out)
    assert main([*argv, "--out", str(tmp_path / "ray"), "--ray", "local", "--json"]) == 0
    on_ray = json.loads(capsys.readouterr().out)
    assert on_ray == {**local, "out": str(tmp_path / "ray")}
    rows = {}
    for name in ("local", "ray"):
        with Dataset.open(tmp_path / name) as ds:
            found, attention = ds.episodes()
            assert not attention
            rows[name] = [(r.episode_id, r.seed, r.prompt, r.label, r.messages) for r in found]
    assert rows["ray"] == rows["local"]
    assert [seed for _, seed, *_ in rows["ray"]] == [4, 5, 6]

    # more episodes go after the ones there, never over them
    before = (tmp_path / "ray" / "episode_000000.mcap").read_bytes()
    more = ["collect", "--scenario", "mirror", "--episodes", "1", "--seed", "9", "--no-sensors"]
    assert main([*more, "--out", str(tmp_path / "ray"), "--ray", "local", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episode_ids"] == ["episode_000003"]
    assert (tmp_path / "ray" / "episode_000000.mcap").read_bytes() == before


@pytest.mark.parametrize("address", ["nowhere", "host:port", ":6379"])
def test_a_bad_ray_address_is_refused_in_one_line(address, tmp_path, capsys):
    argv = ["eval-sweep", "--oracle", "--out", str(tmp_path), "--trials", "1", "--ray", address]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"--ray {address!r}" in err and "auto, local or HOST:PORT" in err
    assert not (tmp_path / TRIALS_FILE).exists()


def test_the_local_path_never_imports_ray(tmp_path):
    import sys

    code = (
        "import sys\n"
        "from studio.cli import main\n"
        f"argv = ['eval-sweep', '--oracle', '--out', {str(tmp_path)!r}, '--cases', 'mirror',\n"
        "        '--lightings', 'normal', '--filters', 'on', '--trials', '1',\n"
        "        '--time-limit', '0.05', '--json']\n"
        "assert main(argv) == 0\n"
        "assert 'ray' not in sys.modules, 'the local sweep imported Ray'\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / TRIALS_FILE).exists()


def test_episodes_that_finish_out_of_order_are_adopted_in_order_with_their_views(cluster, tmp_path):
    from studio.cluster.episodes import collect
    from studio.sim.scene import WorldConfig

    # the long hot/cold episode goes first; the two short mirror ones finish before it
    configs = [WorldConfig("hot_cold", seed=4), WorldConfig("mirror", seed=1)]
    configs.append(WorldConfig("mirror", seed=2))
    outcomes = list(collect(configs, tmp_path, sensors=True))
    assert [o.episode_id for o in outcomes] == [f"episode_{i:06d}" for i in range(3)]
    with Dataset.open(tmp_path) as ds:
        rows, _ = ds.episodes()
    assert [(r.scenario, r.seed) for r in rows] == [("hot_cold", 4), ("mirror", 1), ("mirror", 2)]
    for r in rows:  # the views rendered on the workers (EGL), at 30 Hz of the episode's time
        n_ms = r.messages["/slave/joint_commands"]
        for topic in ("/camera/rgb", "/camera/thermal", "/camera/depth"):
            assert abs(r.messages[topic] - n_ms * 30 / 1000) <= 2, (topic, r.messages)


def test_an_error_a_trial_raises_on_a_worker_is_reported_in_one_line(cluster, tmp_path, capsys):
    run = tmp_path / "runs" / "rgb"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"model": {"variant": "rgb"}}))
    (run / "checkpoints" / "step_0000001.pt").write_bytes(b"not a checkpoint")
    argv = ["eval-sweep", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "report")]
    argv += ["--cases", "mirror", "--lightings", "normal", "--filters", "on", "--trials", "1"]
    assert main([*argv, "--ray", "local", "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"cannot read checkpoint '{run}/checkpoints/step_0000001.pt'" in err, err


def _safenight(*args: str) -> subprocess.CompletedProcess:
    import sys

    cmd = [sys.executable, "-m", "studio.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def test_ray_local_starts_a_cluster_of_its_own_and_an_unreachable_head_is_refused(tmp_path):
    argv = ["eval-sweep", "--oracle", "--cases", "mirror", "--lightings", "normal"]
    argv += ["--filters", "on", "--trials", "2", "--time-limit", "0.05", "--json"]
    done = _safenight(*argv, "--out", str(tmp_path / "a"), "--ray", "local")
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout)["ran"] == 2

    t0 = time.monotonic()
    done = _safenight(*argv, "--out", str(tmp_path / "b"), "--ray", "127.0.0.1:1")
    assert done.returncode == 2 and time.monotonic() - t0 < 60
    (line,) = done.stderr.strip().splitlines()
    assert "--ray '127.0.0.1:1': no Ray head answers there" in line


def test_training_on_ray_streams_its_progress_stops_resumes_and_survives_a_kill(cluster, tmp_path):
    import threading

    from policy.config import preset
    from policy.inference import Policy, checkpoint_paths
    from studio.cluster.training import train_on_ray

    # 100 steps (1.5 s here, alone): the stop asked for at step 3 reaches the task (each side
    # polls every POLL_S) before the run ends, also on a loaded machine
    config = preset("tiny", model={"variant": "rgbtd"}, steps=100, log_every=1, checkpoint_every=10)
    run_dir, stop, events = tmp_path / "run", threading.Event(), []

    def on_event(event: dict) -> None:
        events.append(event)
        if event["event"] == "step" and event["step"] >= 3:
            stop.set()  # as the driver's SIGTERM handler does

    kwargs = {"device": "cpu", "on_event": on_event, "stop": stop}
    train_on_ray("auto", config, "synthetic:2", run_dir, **kwargs)
    end = events[-1]
    assert events[0]["event"] == "start" and end["event"] == "stopped" and end["step"] < 100
    # every event reached the driver, in order, and the task wrote the same progress file
    lines = (run_dir / "progress.jsonl").read_text().splitlines()
    assert [json.loads(line) for line in lines] == events
    assert checkpoint_paths(run_dir)[-1].name == f"step_{end['step']:07d}.pt"

    stop.clear()
    events.clear()
    killed: list[int] = []
    at: list[int] = []  # the step of the checkpoint on disk when the worker was killed
    first = end["step"]

    def kill_at_first_checkpoint() -> None:  # as a preempted node would
        # watched on disk, not through the driver's events: those arrive every POLL_S, by
        # when a tiny run may have finished
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not killed:
            saved = checkpoint_paths(run_dir)
            if saved and int(saved[-1].stem.split("_")[1]) > first:
                at.append(int(saved[-1].stem.split("_")[1]))
                killed.extend(_busy_workers(b"_train_task"))
                for pid in killed:
                    os.kill(pid, signal.SIGKILL)
                return
            time.sleep(0.002)

    killer = threading.Thread(target=kill_at_first_checkpoint, daemon=True)
    killer.start()
    kwargs["on_event"] = events.append
    path = train_on_ray("auto", config, "synthetic:2", run_dir, **kwargs)
    killer.join()
    starts = [e["step"] for e in events if e["event"] == "start"]
    assert killed and starts[0] == end["step"]  # resumed where the stop left it
    # Ray's retry resumed from the checkpoint written just before the kill (whose event the
    # killed task may not have sent)
    assert len(starts) == 2 and starts[1] == at[0]
    assert events[-1] == {"event": "done", "step": 100} and path.endswith("step_0000100.pt")
    assert Policy.load(run_dir).variant == "rgbtd"


def test_training_on_a_cluster_without_a_gpu_refuses_cuda_in_one_line(cluster, tmp_path, capsys):
    argv = ["train", "synthetic:2", "--preset", "tiny", "--steps", "1", "--device", "cuda"]
    assert main([*argv, "--out", str(tmp_path / "run"), "--ray", "auto"]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "--device cuda on the cluster: it has no GPU" in line
    assert not (tmp_path / "run").exists()


def test_the_train_tabs_run_on_the_cluster_is_followed_to_its_end(cluster, tmp_path):
    from studio.app.training import TrainingRun

    address = ray.get_runtime_context().gcs_address  # the child joins this test's cluster
    run = TrainingRun(
        Path("synthetic:2"), tmp_path / "run", variant="rgb", preset="tiny", steps=5, ray=address
    )
    deadline = time.monotonic() + 240
    while not run.finished:
        assert time.monotonic() < deadline, "the cluster run did not finish in 240 s"
        time.sleep(0.5)
    p = run.snapshot()
    assert (p.state, p.step) == ("done", 5) and p.losses, p.message
    assert "--ray" in run.proc.args and address in run.proc.args
    run.stop()
