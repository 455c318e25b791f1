"""On-policy corrections: the scripted expert takes over a drifting rollout from where it is,
without a jump, and its segment is recorded as a teleoperated correction episode at the native
rates; a policy that follows the expert is never taken over; `safenight improve` runs a round
(corrections -> fine-tuning -> held-out evaluation) on the tiny preset and resumes."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import pytest
import torch
from mcap.reader import make_reader

from policy.config import preset
from policy.data import open_source
from policy.inference import Policy
from policy.sampling import sample_probabilities
from policy.train import train
from recorder import Dataset, Recorder, RecorderConfig
from studio.cli import main
from studio.eval.correction import OPERATOR, run_with_takeover
from studio.eval.trials import Oracle
from studio.sim.scene import World, WorldConfig
from studio.teleop.master import VELOCITY_LIMITS_RAD_S

torch.set_num_threads(1)


class Sideways:
    """A policy that slides the TCP sideways and down, 1 cm per tick: it drifts for sure."""

    variant = "test"

    def act(self, observation: Mapping[str, Any]) -> np.ndarray:
        return np.array([0.0, 0.01, -0.006, 0.0, 0.0, 0.0, 0.0])


def _commands_and_states(path) -> tuple[np.ndarray, np.ndarray]:
    from recorder.reader import EpisodeReader

    with EpisodeReader.open(path) as reader:
        cmds = [m.position for m in reader.iter_topic("/slave/joint_commands")]
        states = [m.position for m in reader.iter_topic("/slave/joint_states")]
    return np.array(cmds), np.array(states)


def test_the_expert_takes_over_a_drifting_rollout_where_it_is_and_corrects_it(tmp_path):
    world = WorldConfig("hot_cold", seed=5)
    with Recorder.create(tmp_path, config=RecorderConfig(on_backlog="block")) as rec:
        out = run_with_takeover(
            world, Sideways(), recorder=rec, checkpoint="sideways:test", drift_m=0.08
        )
    assert out.took_over and out.reason == "drift" and not out.policy_success
    assert out.takeover_s is not None and out.takeover_s >= 0.5  # it drifted 8 cm first
    assert out.success  # the scenario's own predicate (MuJoCo: the bottle lifted)

    with Dataset.open(tmp_path) as ds:
        (row,), _ = ds.episodes()
        _, info = ds.show(row.episode_id)
    assert (row.operator, row.label, row.seed) == (OPERATOR, "success", 5)
    assert info.meta is not None and info.meta.checkpoint == "sideways:test"
    assert info.meta.corrects.startswith("sideways:test seed 5 at ")
    # the native rates over the correction: master 500 Hz, slave commands 1 kHz, actions 10 Hz
    n_ms = row.messages["/slave/joint_commands"]
    assert abs(row.messages["/master/joint_states"] - n_ms / 2) <= 1
    assert abs(row.messages["/action"] - n_ms / 100) <= 2
    with (tmp_path / row.path).open("rb") as f:  # the file as its users' reader reads it
        topics = {c.topic for _, c, _ in make_reader(f).iter_messages()}
    assert {"/camera/rgb", "/camera/thermal", "/camera/depth", "/tf"} <= topics

    cmds, states = _commands_and_states(tmp_path / row.path)
    # no jump: the first command is where the slave stood at the takeover (within its
    # tracking of the rollout's set points), and no command steps past the velocity limits
    assert np.abs(cmds[0] - states[0]).max() < 0.03
    steps = np.abs(np.diff(cmds, axis=0)).max(axis=0)
    assert np.all(steps <= np.asarray(VELOCITY_LIMITS_RAD_S) * 1e-3 + 1e-9)
    # and the slave started far from home: it was taken over mid-way, not reset
    home = World(world).home_q
    assert np.abs(states[0] - home).max() > 0.05


def test_a_rollout_that_follows_the_expert_is_never_taken_over(tmp_path):
    with Recorder.create(tmp_path) as rec:
        out = run_with_takeover(
            WorldConfig("buried", seed=2), Oracle(), recorder=rec, checkpoint="oracle"
        )
    assert (out.took_over, out.policy_success, out.episode_id) == (False, True, None)
    assert out.duration_s > 3.0  # it ran the whole scoop-and-lift, not a check at t = 0
    with Dataset.open(tmp_path) as ds:
        assert ds.episodes()[0] == []  # nothing recorded


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """Two scripted hot_cold demonstrations and a tiny rgbt policy trained on them."""
    root = tmp_path_factory.mktemp("improve")
    argv = ["collect", "--scenario", "hot_cold", "--episodes", "2", "--out", str(root / "demos")]
    assert main([*argv, "--json"]) == 0
    cfg = preset("tiny", model={"variant": "rgbt"}, steps=2)
    m = cfg.model
    source = open_source(str(root / "demos"), horizon=m.horizon, image_size=m.image_size)
    train(cfg, source, root / "run", device="cpu")
    return root


def test_improve_runs_one_round_of_corrections_training_and_evaluation(tiny_run, capsys):
    out = tiny_run / "out"
    argv = ["improve", "--checkpoint", str(tiny_run / "run"), "--scenario", "hot_cold"]
    argv += ["--data", str(tiny_run / "demos"), "--out", str(out), "--rounds", "1"]
    argv += ["--episodes", "2", "--steps", "2", "--eval-trials", "2", "--time-limit", "0.3"]
    argv += ["--correction-weight", "3"]
    assert main([*argv, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    r0, r1 = doc["rounds"]
    assert (r0["round"], r0["trials"], r0["took_over"]) == (0, 2, None)
    assert (r1["round"], r1["trials"], r1["rollouts"]) == (1, 2, 2)
    assert r1["took_over"] == 2 and r1["corrections_successful"] >= 1  # a 2-step policy drifts

    with Dataset.open(out / "data") as ds:
        rows, _ = ds.episodes()
    corrections = [r for r in rows if r.operator == OPERATOR]
    assert len(rows) == 4 and len(corrections) == 2
    assert {r.seed for r in corrections} == {500, 501}  # training layouts, not held-out ones
    with Dataset.open(tiny_run / "demos") as ds:
        assert len(ds.episodes()[0]) == 2  # --data itself is never written
    listing = ["dataset", "list", str(out / "data"), "--operator", OPERATOR, "--json"]
    assert main(listing) == 0
    listed = json.loads(capsys.readouterr().out)["episodes"]
    assert sorted(e["episode_id"] for e in listed) == sorted(r.episode_id for r in corrections)

    round_1 = Policy.load(out / "runs" / "round_1", variant="rgbt")  # fine-tuned, loads
    assert (round_1.config.train.steps, round_1.config.train.correction_weight) == (2, 3.0)
    # the fine-tuning drew a correction's samples 3x as often as a demonstration's
    source = open_source(str(out / "data"), horizon=4, image_size=32)
    p = sample_probabilities(source, round_1.config.train)
    assert p is not None
    is_correction = np.array(source.operator_of_sample()) == OPERATOR
    n_c, n_d = is_correction.sum(), (~is_correction).sum()
    assert n_c > 0 and n_d > 0
    assert p[is_correction].sum() == pytest.approx(3 * n_c / (3 * n_c + n_d))
    md = (out / "improve.md").read_text()
    assert "| 0 | - | - |" in md and "| 1 | 2 / 2 |" in md
    assert "reached the prompted / other bottle first |" in md
    for row in doc["rounds"]:  # the choice beside success, from the same trials
        assert row["chose_prompted"] + row["chose_other"] <= row["trials"]
        assert f"| {row['chose_prompted']} / {row['chose_other']} |" in md

    assert main([*argv, "--json"]) == 0  # resumed: every stage done, nothing recorded again
    assert json.loads(capsys.readouterr().out)["rounds"] == doc["rounds"]
    with Dataset.open(out / "data") as ds:
        assert len(ds.episodes()[0]) == 4


def test_improve_refuses_bad_input_in_one_line(tiny_run, capsys):
    base = ["improve", "--checkpoint", str(tiny_run / "run"), "--data", str(tiny_run / "demos")]
    cases = [
        (["--scenario", "hot_cold", "--seed", "990", "--episodes", "20"], "overlap the evaluation"),
        (["--scenario", "hot_cold", "--rounds", "0"], "--rounds must be at least 1"),
        (["--scenario", "mirror"], "invalid choice: 'mirror'"),
    ]
    for extra, message in cases:
        try:
            code = main([*base, *extra, "--out", str(tiny_run / "bad")])
        except SystemExit as exc:  # argparse's own refusal of a choice
            code = exc.code
        assert code == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, err
