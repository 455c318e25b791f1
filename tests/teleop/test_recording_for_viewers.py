"""A teleop recording shows the arm in a viewer: its link tree on /tf, its meshes on /robot.

Read as Foxglove reads it (the mcap library, messages built from the schemas stored in the
file) and checked against pinocchio's forward kinematics of the URDF at the recorded joints,
which shares nothing with the MuJoCo model the frames come from.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from mcap.reader import make_reader

from policy.safety.panda import panda_urdf_path
from recorder import Recorder
from studio.sim.scene import World, WorldConfig
from studio.sim.sensors import SensorRig
from studio.teleop.episode import episode_meta
from studio.teleop.scripted import expert_for
from studio.teleop.session import TeleopSession
from studio.teleop.sink import offer_episode_start


def _messages(path: Path, topic: str) -> list[tuple[int, object]]:
    out = []
    with open(path, "rb") as f:
        for schema, _, msg in make_reader(f).iter_messages(topics=[topic]):
            pool = descriptor_pool.DescriptorPool()
            for fd in FileDescriptorSet.FromString(schema.data).file:
                pool.Add(fd)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            out.append((msg.log_time, cls.FromString(msg.data)))
    return out


def _T(tf) -> np.ndarray:  # type: ignore[no-untyped-def]
    r, p = tf.rotation, tf.translation
    T = np.eye(4)
    T[:3, :3] = pin.Quaternion(r.w, r.x, r.y, r.z).toRotationMatrix()
    T[:3, 3] = (p.x, p.y, p.z)
    return T


def test_the_arm_is_on_tf_as_a_tree_that_matches_the_urdf_and_its_meshes_follow_it(
    tmp_path: Path,
) -> None:
    world = World(WorldConfig("buried", seed=3))  # the scoop replaces the hand
    rig = SensorRig(world)
    try:
        with Recorder.create(tmp_path) as rec:
            rec.begin_episode(episode_meta(world, operator="test"))
            offer_episode_start(rec, world, rig.cameras())
            session = TeleopSession(world, sink=rec, sensors=rig)
            expert = expert_for(world, seed=3)
            for _ in range(600):
                if session.step_index % 2 == 0:
                    session.set_target(*expert.trajectory.sample(session.step_index * 1e-3))
                session.step()
            session.finish()
            path = rec.save_episode().path
    finally:
        rig.close()

    states = {
        t: [j.position for j in m.joints[:7]] for t, m in _messages(path, "/slave/joint_states")
    }
    model = pin.buildModelFromUrdf(str(panda_urdf_path()))
    data = model.createData()
    link7 = model.getFrameId("panda_link7")
    flange = model.getFrameId("panda_link8")
    tfs = _messages(path, "/tf")
    assert len(tfs) >= 15  # camera rate over 0.6 s
    moved = []
    for t, msg in tfs[1:]:  # the first holds only the cameras, given once at t = 0
        frames = {tf.child_frame_id: (tf.parent_frame_id, _T(tf)) for tf in msg.transforms}
        assert {"rgbd_camera", "thermal_camera", "slave_ee", "panda_link0"} <= set(frames)

        def in_world(name: str, frames: dict = frames) -> np.ndarray:  # type: ignore[type-arg]
            parent, T = frames[name]
            return T if parent == "world" else in_world(parent, frames) @ T

        if t not in states:  # t = 0: rendered before the first measured state (at 1 ms)
            continue
        q = np.zeros(model.nq)
        q[:7] = states[t]
        pin.framesForwardKinematics(model, data, q)
        for frame_id, name in ((link7, "panda_link7"), (flange, "panda_link8")):
            np.testing.assert_allclose(in_world(name), data.oMf[frame_id].homogeneous, atol=1e-6)
        moved.append(in_world("panda_link8")[:3, 3])
    assert len(moved) >= 15
    assert np.ptp(np.array(moved), axis=0).max() > 0.002  # the arm moved while recording

    ((_, scene),) = _messages(path, "/robot")
    by_frame = {e.frame_id: e for e in scene.entities}
    assert set(by_frame) <= set(frames) and {"panda_link0", "tool_scoop"} <= set(by_frame)
    triangles = 0
    for e in scene.entities:
        assert e.frame_locked and e.models
        for m in e.models:
            assert m.media_type == "model/stl"
            (count,) = np.frombuffer(m.data[80:84], "<u4")
            assert len(m.data) == 84 + 50 * int(count)  # a well-formed binary STL
            triangles += int(count)
    assert triangles > 5000


def test_the_review_shows_an_object_where_the_recording_had_it(tmp_path: Path) -> None:
    """A bottle moved mid-recording (knocked aside) stands there in the Dataset tab's 3D review
    at that time, and at its start pose before; the review reads it from the file's /tf."""
    import mujoco
    import viser

    from studio.app.episode_view import EpisodeView

    world = World(WorldConfig("hot_cold", seed=5, prompt="Pick the hot water bottle"))
    rig = SensorRig(world)
    m, d = world.model, world.data
    body = m.body("cold_bottle").id
    adr = int(m.jnt_qposadr[m.body_jntadr[body]])
    start = d.xpos[body].copy()
    try:
        with Recorder.create(tmp_path) as rec:
            rec.begin_episode(episode_meta(world, operator="test"))
            offer_episode_start(rec, world, rig.cameras())
            session = TeleopSession(world, sink=rec, sensors=rig)
            for step in range(800):
                if step == 300:  # knocked 12 cm sideways, upright, at rest on the table
                    d.qpos[adr + 1] += 0.12
                    d.qvel[m.body_dofadr[body] : m.body_dofadr[body] + 6] = 0.0
                    mujoco.mj_forward(m, d)
                session.step()
            session.finish()
            moved = d.xpos[body].copy()
            path = rec.save_episode().path
    finally:
        rig.close()
    assert abs(moved[1] - start[1] - 0.12) < 0.01  # it stayed where it was put

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        review = EpisodeView(server, path, visible=False)
        try:
            review.at(0.1)
            np.testing.assert_allclose(review.world.data.xpos[body], start, atol=2e-3)
            review.at(review.duration_s)
            np.testing.assert_allclose(review.world.data.xpos[body], moved, atol=2e-3)
            assert review.objects_recorded
        finally:
            review.close()
    finally:
        server.stop()


def test_the_review_says_when_a_recording_has_no_object_poses(tmp_path: Path) -> None:
    """An episode without /tf object frames (here: recorded without views, as before the
    frames existed) is reviewed with the objects at their start poses, and says so."""
    import viser

    from studio.app.episode_view import EpisodeView
    from studio.teleop.episode import run_scripted_episode

    with Recorder.create(tmp_path) as rec:
        cfg = WorldConfig("hot_cold", seed=2, prompt="Pick the hot water bottle")
        outcome = run_scripted_episode(cfg, recorder=rec, sensors=False)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        review = EpisodeView(server, tmp_path / f"{outcome.episode_id}.mcap", visible=False)
        try:
            assert not review.objects_recorded
        finally:
            review.close()
    finally:
        server.stop()
