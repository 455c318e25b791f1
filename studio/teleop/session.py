"""One teleoperation session: the 1 ms loop of the master -> slave pipeline.

Per physics step (1 ms of simulated time, the clock):
  every 2 ms  the leader gives the master's reading (the    -> sink.add_master_joints (500 Hz)
              simulator's: one IK step; studio.teleop.leader)
  every 1 ms  the bridge emits a slave command              -> sink.add_slave_command (1 kHz)
              physics steps; the slave's state is read      -> sink.add_slave_state   (1 kHz)
  (filter on) each master reading passes the CBF-QP filter first (`safe_follow`) and the slave
              follows the safe reference                    -> sink.add_safety_filter (10 Hz)
  at 30 Hz    the three views are rendered (if a rig)        -> sink.add_camera_frames
              (with a `RenderThread` one camera period later, still stamped with their own t)
  at 10 Hz    the previous action label is completed        -> sink.add_action
Timestamps are simulated time from the episode start, on the 1 ms / 2 ms grids. `run(seconds)`
runs as fast as the machine allows (batch); `run(seconds, paced=True)` keeps pace with the wall
clock (interactive). The rates are the same either way. A batch session given a `RenderThread`
renders each frame on that thread while it steps on; call `finish()` at the end so the last
frame reaches the sink.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from policy.safety.kinematics import PandaKinematics
from policy.safety.panda import end_effector
from studio.sim.render_thread import RenderThread
from studio.sim.robot_frames import tf_frames
from studio.sim.scene import World
from studio.sim.sensors import Frames, SensorRig
from studio.teleop.actions import ee_delta_action
from studio.teleop.bridge import MasterSlaveBridge
from studio.teleop.errors import TeleopError
from studio.teleop.leader import Leader
from studio.teleop.master import MasterFollower
from studio.teleop.rates import MASTER_EVERY, POLICY_EVERY, STEP_NS, camera_due
from studio.teleop.safe_follow import SafeFollower
from studio.teleop.sink import TeleopSink, offer_frames, offer_slave_state
from studio.teleop.slave import Slave

log = logging.getLogger(__name__)


class TeleopSession:
    """Drives `world` from operator targets. Not thread-safe: the physics thread owns it."""

    def __init__(
        self,
        world: World,
        *,
        sink: TeleopSink | None = None,
        sensors: SensorRig | RenderThread | None = None,
        start_q: np.ndarray | None = None,
        leader: Leader | None = None,
        slave: Slave | None = None,
    ):
        """`start_q`: the slave's joint set point to take over from (a policy rollout's, when an
        operator takes control mid-way); the master is placed there and the slave's commands
        continue from it, so neither jumps. Default: the home pose of a fresh world. `leader`:
        where the master's readings come from (studio.teleop.leader; default the simulator's
        IK master). The slave's commands start from its own set point either way, so a real
        master away from it is reached at the bridge's velocity limits, never in a jump.
        `slave`: a real slave arm (studio.teleop.slave) that the master's readings go to, its
        own states recorded and mirrored on the simulated slave; the master then starts where
        the real slave is measured."""
        self.world = world
        self.sink = sink
        self.sensors = sensors
        self.slave = slave
        self._kinematics: PandaKinematics | None = None
        if slave is not None:
            if start_q is None:
                start_q = slave.state().q
            # the action labels come from the real arm's joints, not from its mirror's lag
            self._kinematics = PandaKinematics.for_end_effector(world.scenario.end_effector)
        q0 = world.home_q if start_q is None else np.asarray(start_q, dtype=float)
        # the simulator's master; with a real leader it still holds the gripper command
        self.master = MasterFollower(end_effector(world.scenario.end_effector), q0)
        self.leader: Leader = self.master if leader is None else leader
        self.bridge = MasterSlaveBridge(q0)
        if start_q is not None:
            world.set_master(q0)
        self.step_index = 0
        self.last_frames: Frames | None = None
        self._label_pose: np.ndarray | None = None
        self._label_gripper = False
        self._frame_index = 0
        self.counts = {"master": 0, "command": 0, "state": 0, "frames": 0, "actions": 0}
        self.follower: SafeFollower | None = None  # the safety filter between master and slave

    def set_filter(self, on: bool) -> None:
        """Put the CBF-QP filter between master and slave (from the slave's current reference)
        or take it out (the slave then follows the master's joints again, at its velocity
        limits)."""
        if on and self.slave is not None:
            raise TeleopError(
                "a real slave runs the bench's safety filter in its own loop (bench file "
                "[workcell]); the simulator's filter does not stand between them"
            )
        if on and self.follower is None:
            self.follower = SafeFollower(self.world, self.bridge.q_cmd)
        elif not on:
            self.follower = None

    @property
    def t_ns(self) -> int:
        return self.step_index * STEP_NS

    def T_base_slave_tcp(self) -> np.ndarray:
        if self.slave is not None and self._kinematics is not None:
            return np.asarray(self._kinematics.tcp_pose(self.slave.state().q))
        return self.world.T_base_slave_tcp()

    def set_target(self, T_base_tcp: np.ndarray, gripper_closed: bool | None = None) -> None:
        self.master.set_target(T_base_tcp, gripper_closed)

    def step(self) -> None:
        """Advance one 1 ms physics step through the whole pipeline. With a real slave, the
        master's readings go to it, and its newest state is recorded (on the session's 1 kHz
        grid) and set as the simulated slave's set point, the real arm's mirror."""
        t_ns, world, sink, grip = self.t_ns, self.world, self.sink, self.master.gripper_closed
        slave, f = self.slave, self.follower  # no follower with a real slave (`set_filter`)
        if self.step_index % MASTER_EVERY == 0:
            q_master = self.leader.step()
            world.set_master(q_master, grip)
            if slave is not None:
                slave.push(q_master, grip)
            else:
                self.bridge.push_reading(q_master if f is None else f.command(q_master))
            self.counts["master"] += 1
            if sink is not None:
                sink.add_master_joints(t_ns, q_master, float(grip))
        if self.step_index % POLICY_EVERY == 0:
            self._label_action(t_ns)
            if f is not None:
                f.end_period(sink if self.step_index > 0 else None, t_ns)
        if self.sensors is not None and camera_due(self.step_index):
            self._render(t_ns)
        if slave is None:
            q_cmd = self.bridge.next_command()
            world.set_slave_command(q_cmd, grip, qd_cmd=self.bridge.qd_cmd)
        else:
            arm = slave.state()
            q_cmd = arm.q_d  # what the real slave's loop last commanded
            world.set_slave_command(arm.q, grip, qd_cmd=arm.dq)
        self.counts["command"] += 1
        if sink is not None:
            sink.add_slave_command(t_ns, q_cmd, float(grip))
        world.step(1)
        if f is not None:
            f.after_physics_step()
        self.step_index += 1
        self.counts["state"] += 1
        if sink is None:
            return
        if slave is None:  # measured after the step: on the 1 kHz grid at t = (i + 1) ms
            offer_slave_state(sink, self.t_ns, world)
        else:
            sink.add_slave_state(self.t_ns, arm.q, arm.dq, arm.tau, arm.gripper_width_m)

    def gripper_width(self) -> float:
        if self.slave is not None:
            return self.slave.state().gripper_width_m
        return self.world.gripper_width()

    def _label_action(self, t_ns: int) -> None:
        pose = self.T_base_slave_tcp()
        if self._label_pose is not None:
            a = ee_delta_action(self._label_pose, pose, self._label_gripper)
            self.counts["actions"] += 1
            if self.sink is not None:
                self.sink.add_action(t_ns - POLICY_EVERY * STEP_NS, a)
        self._label_pose, self._label_gripper = pose, self.master.gripper_closed

    def _render(self, t_ns: int) -> None:
        sensors = self.sensors
        if self.sink is not None:
            world = self.world
            tf = tf_frames(world.model, world.data, world.slave.tcp_site, world.moving_objects)
            self.sink.add_transforms(t_ns, tf)
        if isinstance(sensors, RenderThread):
            self._deliver(sensors.submit(self.world.data, self._frame_index, t_ns))
        else:
            assert sensors is not None
            self._deliver((t_ns, sensors.render(self.world.data, self._frame_index)))
        self._frame_index += 1

    def _deliver(self, stamped: tuple[int, Frames] | None) -> None:
        if stamped is None:
            return
        t_ns, frames = stamped
        self.last_frames = frames
        self.counts["frames"] += 1
        if self.sink is not None:
            offer_frames(self.sink, t_ns, frames)

    def finish(self) -> None:
        """Hand out the frame still being rendered on a `RenderThread` (no-op otherwise)."""
        if isinstance(self.sensors, RenderThread):
            self._deliver(self.sensors.drain())

    def run(self, seconds: float, *, paced: bool = False) -> None:
        """Run `seconds` of simulated time (whole milliseconds)."""
        n = int(round(seconds * 1000))
        t_wall0, i0 = time.perf_counter(), self.step_index
        for _ in range(n):
            self.step()
            if paced:
                ahead = (self.step_index - i0) * 1e-3 - (time.perf_counter() - t_wall0)
                if ahead > 0.002:
                    time.sleep(ahead)
