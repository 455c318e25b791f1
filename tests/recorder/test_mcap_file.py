"""The episode file as the mcap library itself (and so Foxglove) reads it."""

from __future__ import annotations

import json
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np
from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from mcap.reader import make_reader

from recorder import Recorder, topics
from recorder.recorder import EpisodeSummary
from recorder.synthetic import example_meta

MakeEpisode = Callable[..., EpisodeSummary]

NATIVE = {topics.MASTER_JOINT_STATES, topics.SLAVE_JOINT_COMMANDS, topics.SLAVE_JOINT_STATES}
CONTRACT_TOPICS = {
    *NATIVE,
    topics.CAMERA_RGB,
    topics.CAMERA_THERMAL,
    topics.CAMERA_DEPTH,
    topics.THERMAL_TEMPERATURE,
    topics.DEPTH_METERS,
    topics.ACTION,
    topics.TF,
    topics.CALIBRATION_RGBD,
    topics.CALIBRATION_THERMAL,
}


def _summary(path):  # type: ignore[no-untyped-def]
    with open(path, "rb") as f:
        reader = make_reader(f)
        return reader.get_summary(), list(reader.iter_metadata())


def test_episode_has_every_contract_topic_with_foxglove_schemas(make_episode: MakeEpisode) -> None:
    ep = make_episode(1.0, safety=True)
    summary, _ = _summary(ep.path)
    by_topic = {ch.topic: ch for ch in summary.channels.values()}
    assert set(by_topic) == CONTRACT_TOPICS | {topics.SAFETY_FILTER}
    for topic, ch in by_topic.items():
        schema = summary.schemas[ch.schema_id]
        expected_name, expected_encoding = topics.TOPIC_SCHEMAS[topic]
        assert (schema.name, ch.message_encoding) == (expected_name, expected_encoding)
        assert schema.encoding == expected_encoding == "protobuf"
    assert summary.schemas[by_topic[topics.CAMERA_RGB].schema_id].name == "foxglove.CompressedImage"
    assert summary.schemas[by_topic[topics.DEPTH_METERS].schema_id].name == "foxglove.RawImage"
    assert summary.schemas[by_topic[topics.TF].schema_id].name == "foxglove.FrameTransforms"


def test_action_and_filter_messages_decode_by_reflection_from_the_files_own_schema(
    make_episode: MakeEpisode,
) -> None:
    """As a viewer decodes them (Rerun's and Foxglove's protobuf path): a message class built
    from the schema record's FileDescriptorSet alone, in a fresh pool, reads every field."""
    from google.protobuf import descriptor_pool, message_factory
    from google.protobuf.descriptor_pb2 import FileDescriptorSet

    ep = make_episode(1.0, safety=True)
    seen: dict[str, object] = {}
    with open(ep.path, "rb") as f:
        for schema, ch, msg in make_reader(f).iter_messages(
            topics=[topics.ACTION, topics.SAFETY_FILTER]
        ):
            if ch.topic in seen:
                continue
            pool = descriptor_pool.DescriptorPool()
            for fd in FileDescriptorSet.FromString(schema.data).file:
                pool.Add(fd)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            seen[ch.topic] = cls.FromString(msg.data)
    action, step = seen[topics.ACTION], seen[topics.SAFETY_FILTER]
    assert len(action.translation) == len(action.rotation) == 3  # type: ignore[attr-defined]
    assert action.gripper in (0.0, 1.0)  # type: ignore[attr-defined]
    assert len(step.dq_nominal) == len(step.dq_safe) == 7  # type: ignore[attr-defined]


def test_actions_and_filter_steps_of_files_from_before_protobuf_still_read() -> None:
    """Files written before the protobuf messages hold JSON on /action and /safety/filter."""
    import json

    from recorder import codec

    a = codec.decode(
        topics.SCHEMA_ACTION,
        5,
        json.dumps({"translation": [0.1, 0, 0], "rotation": [0, 0, 0.2], "gripper": 1}).encode(),
    )
    assert list(a.action) == [0.1, 0, 0, 0, 0, 0.2, 1]  # type: ignore[union-attr]
    record = {"dq_nominal": [0] * 7, "dq_safe": [1] * 7, "intervened": True}
    s = codec.decode(
        topics.SCHEMA_SAFETY_FILTER,
        5,
        json.dumps({**record, "intervention": 0.5, "active_constraints": ["box"]}).encode(),
    )
    assert s.intervened and s.active_constraints == ("box",) and s.violation_steps == 0  # type: ignore[union-attr]


def test_teleop_episode_has_no_safety_topic(make_episode: MakeEpisode) -> None:
    summary, _ = _summary(make_episode(0.5).path)
    assert {ch.topic for ch in summary.channels.values()} == CONTRACT_TOPICS


def _origin_ns(metadata) -> int:  # type: ignore[no-untyped-def]
    (episode,) = [m for m in metadata if m.name == "episode"]
    return int(episode.metadata["time_origin_ns"])


def test_native_rates_are_exact_per_simulated_second(make_episode: MakeEpisode) -> None:
    ep = make_episode(2.0)
    origin = _origin_ns(_summary(ep.path)[1])
    per_second: dict[tuple[str, int], int] = defaultdict(int)
    with open(ep.path, "rb") as f:
        for _, ch, msg in make_reader(f).iter_messages(topics=sorted(NATIVE)):
            per_second[(ch.topic, (msg.log_time - origin) // 1_000_000_000)] += 1
    for second in (0, 1):
        assert per_second[(topics.MASTER_JOINT_STATES, second)] == 500
        assert per_second[(topics.SLAVE_JOINT_COMMANDS, second)] == 1000
        assert per_second[(topics.SLAVE_JOINT_STATES, second)] == 1000
    assert ep.messages[topics.CAMERA_RGB] == 60  # 30 Hz


def test_log_times_are_wall_clock_and_never_decrease_per_topic(make_episode: MakeEpisode) -> None:
    before = time.time_ns()
    ep = make_episode(1.5)
    origin = _origin_ns(_summary(ep.path)[1])
    assert before <= origin <= time.time_ns()  # viewers show the day it was recorded
    last: dict[str, int] = {}
    with open(ep.path, "rb") as f:
        for _, ch, msg in make_reader(f).iter_messages(log_time_order=False):
            assert msg.log_time >= last.get(ch.topic, 0)
            assert msg.publish_time == msg.log_time
            last[ch.topic] = msg.log_time
    assert last[topics.SLAVE_JOINT_STATES] - origin == 1_499_000_000


def test_late_messages_are_written_in_log_time_order_in_chunks_of_at_most_the_span(
    root: Path,
) -> None:
    """As in the studio: camera frames arrive ~40 ms after the joints of their instant, actions
    100 ms after; a streaming reader must still see time only go forward."""
    ms = 1_000_000
    with Recorder.create(root) as rec:
        rec.begin_episode(example_meta())
        img = np.zeros((8, 8, 3), np.uint8)
        for tick in range(2000):
            t = tick * ms
            rec.add_slave_state(t, np.zeros(7), np.zeros(7), np.zeros(7), 0.04)
            if tick % 33 == 0 and tick >= 40:
                rec.add_camera_frames(t - 40 * ms, rgb=img)
            if tick % 100 == 0 and tick >= 100:
                rec.add_action(t - 100 * ms, np.zeros(7))
        ep = rec.save_episode()
    summary, metadata = _summary(ep.path)
    origin = _origin_ns(metadata)
    with open(ep.path, "rb") as f:
        msgs = [(ch.topic, m) for _, ch, m in make_reader(f).iter_messages(log_time_order=False)]
    log_times = [m.log_time for _, m in msgs]
    assert log_times == sorted(log_times)  # file order is log-time order
    assert all(m.publish_time == m.log_time for _, m in msgs)  # none later than the window
    assert {m.log_time - origin for t, m in msgs if t == topics.ACTION} == {
        k * 100 * ms for k in range(19)
    }
    for ci in summary.chunk_indexes:
        assert ci.message_end_time - ci.message_start_time < 500 * ms


def test_episode_metadata_record_names_the_conditions(make_episode: MakeEpisode) -> None:
    ep = make_episode(0.3, variant="thermal", checkpoint="ckpt/step_1000.pt")
    _, metadata = _summary(ep.path)
    (episode,) = [m for m in metadata if m.name == "episode"]
    rec = episode.metadata
    assert rec["scenario"] == "hot_cold" and rec["prompt"] == "pick up the hot cup"
    assert rec["seed"] == "7" and rec["lighting"] == "dim" and rec["operator"] == "scripted"
    assert rec["variant"] == "thermal" and rec["checkpoint"] == "ckpt/step_1000.pt"
    assert rec["start_time"] and rec["end_effector"] and "software_version" in rec
    assert json.loads(rec["initial_objects"])["hot_cup"]["temperature_c"] == 60


def test_chunks_are_zstd_indexed_and_at_most_half_a_second(make_episode: MakeEpisode) -> None:
    summary, _ = _summary(make_episode(2.0).path)
    assert len(summary.chunk_indexes) >= 4
    for ci in summary.chunk_indexes:
        assert ci.compression == "zstd"
        assert ci.message_index_offsets
        assert ci.message_end_time - ci.message_start_time < 500_000_000


def test_protobuf_payloads_decode_from_the_schema_in_the_file(make_episode: MakeEpisode) -> None:
    """What Foxglove does: build the message class from the file's descriptor set."""
    ep = make_episode(0.2)
    seen = set()
    with open(ep.path, "rb") as f:
        for schema, ch, msg in make_reader(f).iter_messages():
            if schema is None or schema.encoding != "protobuf" or ch.topic in seen:
                continue
            seen.add(ch.topic)
            pool = descriptor_pool.DescriptorPool()
            for fd in FileDescriptorSet.FromString(schema.data).file:
                pool.Add(fd)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            decoded = cls.FromString(msg.data)
            if ch.topic == topics.SLAVE_JOINT_STATES:
                assert [j.name for j in decoded.joints][-1] == "gripper"
                assert len(decoded.joints) == 8 and decoded.joints[0].HasField("effort")
            if ch.topic == topics.CAMERA_RGB:
                assert decoded.format == "jpeg" and decoded.frame_id == "rgbd_camera"
            if ch.topic == topics.DEPTH_METERS:
                assert decoded.encoding == "16UC1" and decoded.step == 2 * decoded.width
    assert topics.CALIBRATION_THERMAL in seen and topics.TF in seen
