"""Review one recorded episode: the slave and the scenario's objects in 3D, and the three
views, at any time of the file (the Dataset tab's scrubber). Runs on the review worker only.

The world is rebuilt from the episode's `episode` record (scenario, seed, layout, prompt,
lighting), so the objects stand where the scenario placed them at start; the slave follows the
recorded `/slave/joint_states` (fingers from the recorded width), and the moving objects
(bottles, the buried target) their `object/<name>` frames on `/tf` (files from before those
frames keep the objects at their start poses).
"""

from __future__ import annotations

import logging
from pathlib import Path

import mujoco
import numpy as np
import viser

from recorder import EpisodeReader, topics
from recorder.messages import ImageSample, JointSample, TransformsSample
from studio.app.scene_view import SHOWN_GROUPS, SceneView
from studio.errors import StudioInputError
from studio.sim import groups
from studio.sim.scene import World, WorldConfig

log = logging.getLogger(__name__)
# not "/episode": the scene tree's "Edit props for /episode" would match the Episode field
ROOT = "/review"


class EpisodeView:
    def __init__(self, server: viser.ViserServer, path: Path, *, visible: bool) -> None:
        self.reader = EpisodeReader.open(path)
        meta = self.reader.meta
        if meta is None:
            raise StudioInputError(f"{path.name} has no episode record")
        self.meta = meta
        cfg = WorldConfig(
            meta.scenario,
            seed=meta.seed,
            variant=meta.layout or None,
            prompt=meta.prompt,
            lighting=meta.lighting,
        )
        self.world = World(cfg)
        m = self.world.model
        self._qadr = np.array([m.joint(j).qposadr[0] for j in self.world.slave.joints])
        self._fadr = (
            np.array([m.joint(j).qposadr[0] for j in self.world.slave.finger_joints])
            if self.world.has_fingers
            else None
        )
        # object frame on /tf -> its free joint's qpos address (position, then quaternion wxyz)
        self._free = {
            frame: int(m.jnt_qposadr[m.body_jntadr[b]]) for frame, b in self.world.moving_objects
        }
        # files from before the object frames existed: the review says it shows start poses
        self.objects_recorded = not self._free or self._has_object_frames()
        shown = [g for g in SHOWN_GROUPS if g != groups.MASTER_VISUAL]
        self.view = SceneView(server, m, root=ROOT, groups_shown=shown, visible=visible)
        self.duration_s = self.reader.duration_s

    def at(self, t_s: float) -> dict[str, np.ndarray]:
        """Move the 3D slave to time t_s [s from start]; returns the views (H, W, 3) there."""
        t_ns = self.reader.start_ns + int(round(t_s * 1e9))
        js = self.reader.seek(topics.SLAVE_JOINT_STATES, t_ns)
        d = self.world.data
        if isinstance(js, JointSample):
            d.qpos[self._qadr] = js.position
            if self._fadr is not None:
                d.qpos[self._fadr] = js.gripper / 2
        if self._free and topics.TF in self.reader.topics:
            tf = self.reader.seek(topics.TF, t_ns)
            if isinstance(tf, TransformsSample):
                for frame, (_, T) in tf.transforms.items():
                    adr = self._free.get(frame)
                    if adr is not None:
                        d.qpos[adr : adr + 3] = T[:3, 3]
                        mujoco.mju_mat2Quat(d.qpos[adr + 3 : adr + 7], T[:3, :3].reshape(9))
        mujoco.mj_forward(self.world.model, d)
        self.view.update(d)
        images = {}
        for view, (topic, _) in topics.VIEWS.items():
            if topic in self.reader.topics:
                s = self.reader.seek(topic, t_ns)
                if s is None:  # before the view's first frame (it comes a few ms in): show it
                    s = next(iter(self.reader.iter_topic(topic)), None)
                if isinstance(s, ImageSample):
                    images[view] = s.image
        return images

    def _has_object_frames(self) -> bool:
        if topics.TF not in self.reader.topics:
            return False
        mid = self.reader.seek(topics.TF, (self.reader.start_ns + self.reader.end_ns) // 2)
        return isinstance(mid, TransformsSample) and any(f in self._free for f in mid.transforms)

    def close(self) -> None:
        self.view.remove()
        self.reader.close()
