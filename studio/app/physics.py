"""The physics thread: owns the `World` and its `TeleopSession`, steps 1 kHz paced to the wall.

Between steps it applies what the page requested (a new world, a master target, joints, the
gripper, the clutch, Record / Stop / Discard, a replay taken over). While the 3D view shows an
episode or a replay (`StudioState.bench_hidden`) the bench holds: it applies requests but does
not step, so the replay's rollouts and the review get the CPU (one core, and the GIL, are
otherwise spent on a robot nobody sees); a recording in progress, or one asked for, keeps it
running. An episode begins and ends on a 100 ms policy tick, so it holds whole periods of every
stream (n 1 kHz commands = 2 n 500 Hz master readings). It holds `state.lock` while stepping, so
the sensor thread's snapshots (taken under the same lock) always fall between two steps. It
never renders, encodes or writes files.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping

import cv2
import numpy as np

from policy.safety.filter import SafetyFilter
from recorder.metadata import CORRECTION_OPERATOR
from studio.app.recording import LiveRecording
from studio.app.state import Requests, StudioState, Takeover
from studio.errors import StudioError
from studio.sim.clearance import Clearance
from studio.sim.guard import scenario_filter
from studio.sim.scene import World, WorldConfig
from studio.sim.sensors import CameraModel
from studio.teleop.errors import TeleopError
from studio.teleop.leader import Leader
from studio.teleop.rates import POLICY_EVERY
from studio.teleop.session import TeleopSession
from studio.teleop.slave import Slave

log = logging.getLogger(__name__)
STEPS_PER_SLICE = 5  # physics steps per lock hold [ms of simulated time]
MAX_LAG_S = 0.25  # behind the wall clock by more than this: drop the lag, do not sprint
HOLD_POLL_S = 0.02  # while held: how often requests are looked at [s]


class PhysicsThread(threading.Thread):
    def __init__(
        self,
        state: StudioState,
        config: WorldConfig,
        recording: LiveRecording,
        leader: Leader | None = None,
        slave: Slave | None = None,
    ):
        """`leader`: a real master (studio.teleop.leader); default the simulator's. `slave`: a
        real slave arm (studio.teleop.slave); default the simulator's."""
        super().__init__(name="physics", daemon=True)
        self.state = state
        self.recording = recording
        self.leader, self.slave = leader, slave
        self._lost_said = self._slave_said = False
        self.world = World(config)
        self.session = TeleopSession(self.world, leader=leader, slave=slave)
        self.generation = 0
        self.cameras: Mapping[str, CameraModel] | None = None  # set by the sensor thread
        self._record_pending: str | None = None
        self._operator = "browser"
        self._filter_on = False  # kept across scenario changes
        self._engaged = True  # the clutch: inputs move the master's target (kept across worlds)
        self._meta: dict[str, str] = {}  # EpisodeMeta fields of the next recording (a correction)
        self._distance: tuple[int, SafetyFilter] | None = None  # (generation, its filter)
        self._clearance: tuple[int, Clearance] | None = None  # (generation, MuJoCo's contacts)
        self._rates = (time.perf_counter(), 0, 0)
        self.held = threading.Event()  # set while the bench holds (read by the sensor thread)

    # ---- requests ----------------------------------------------------------------------------
    def _apply(self, req: Requests) -> None:
        if req.takeover is not None:
            if self.leader is None and self.slave is None:
                self._take_over(req.takeover)
            else:  # the slave would start at the rollout's pose, the master is elsewhere
                self.state.notify(
                    "Take over refused",
                    "a real arm is on the bench: take over needs the simulated master and slave",
                )
        if req.world is not None:
            self.recording.end(keep=True, success=self.world.success())
            try:
                world = World(req.world)
            except Exception as exc:  # one bad request must not stop the bench for everyone
                if not isinstance(exc, StudioError):
                    log.exception("building the world %s failed", req.world)
                self.state.notify("Scenario not changed", str(exc))
            else:
                self._install(world)
        s = self.session
        self._clutch(req)
        self._by_hand(req)
        try:
            if req.joints_rad is not None:
                s.master.set_joints(req.joints_rad)
                self.state.master_target_version += 1
            if req.T_base_target is not None:
                s.set_target(req.T_base_target, None)
            if req.jog_world_m is not None or req.jog_rot_world_rad is not None:
                T_world_base = self.T_world_master_base()
                T_world = T_world_base @ s.master.T_base_target
                if req.jog_world_m is not None:
                    T_world[:3, 3] += req.jog_world_m
                if req.jog_rot_world_rad is not None:  # about the target's own point
                    R, _ = cv2.Rodrigues(req.jog_rot_world_rad.reshape(3, 1))
                    T_world[:3, :3] = R @ T_world[:3, :3]
                s.set_target(np.linalg.solve(T_world_base, T_world), None)
                self.state.master_target_version += 1  # the gizmo follows the keys
        except TeleopError as exc:
            self.state.notify("Target refused", str(exc))
            self.state.master_target_version += 1  # puts the gizmo back on the held target
        if req.gripper_closed is not None:
            s.master.gripper_closed = req.gripper_closed
        if req.safety_filter is not None:
            try:
                s.set_filter(req.safety_filter)
                self._filter_on = req.safety_filter
            except TeleopError as exc:  # a real slave: the bench's filter is always on
                self.state.notify("Filter unchanged", str(exc))
        if req.record is not None:
            self._record_pending, self._operator = req.record, req.operator
            self._meta = {}

    def _take_over(self, t: Takeover) -> None:
        """A replay's world onto the bench: the master placed at the slave's last set point (so
        neither jumps), and a correction episode recorded from there until Stop."""
        self.recording.end(keep=True, success=self.world.success())
        self._install(t.world, start_q=t.start_q)
        self._engaged = True
        self._record_pending, self._operator = "start", CORRECTION_OPERATOR
        self._meta = {"checkpoint": t.checkpoint, "corrects": t.corrects}

    def _install(self, world: World, start_q: np.ndarray | None = None) -> None:
        """`world` on the bench, a new session on it (from `start_q`, default home)."""
        self.world = world
        self.session = TeleopSession(world, start_q=start_q, leader=self.leader, slave=self.slave)
        if self.slave is None:  # a real slave runs the bench's filter in its own loop
            self.session.set_filter(self._filter_on)
        self.generation += 1
        self.cameras = None  # the sensor thread calibrates the new world's cameras
        self.state.master_target_version += 1

    def _clutch(self, req: Requests) -> None:
        """Apply a clutch change; while it is open, drop the requests that move the target."""
        if req.clutch_engaged is not None and req.clutch_engaged != self._engaged:
            self._engaged = req.clutch_engaged
            if self._engaged:  # re-anchored where the master is: engaging never jumps
                master = self.session.master
                master.set_target(master.T_base_tcp(), None)
            self.state.master_target_version += 1
        moves = (req.T_base_target, req.jog_world_m, req.jog_rot_world_rad)
        if not self._engaged and any(m is not None for m in moves):
            req.T_base_target = req.jog_world_m = req.jog_rot_world_rad = None
            self.state.notify("Clutch open", "the inputs do not move the arm: press C to engage")
            self.state.master_target_version += 1  # the gizmo back on the held target

    def _say_arm_lost(self) -> None:
        """Say once in the page that a real master stopped answering (the slave holds), or that
        a real slave stopped (a reflex, a lost link: libfranka's recovery has stopped it)."""
        error = getattr(self.leader, "error", None)
        if error and not self._lost_said:
            self._lost_said = True
            self.state.notify("Master lost", f"{error}; the slave holds at its last reading")
        stopped = None if self.slave is None else self.slave.error
        if stopped and not self._slave_said:
            self._slave_said = True
            self.state.notify("Slave stopped", f"{stopped}; restart the studio to drive it again")

    def _by_hand(self, req: Requests) -> None:
        """With a real master, drop the requests that would move the simulator's master."""
        moves = (req.T_base_target, req.jog_world_m, req.jog_rot_world_rad, req.joints_rad)
        if self.session.leader.steerable or all(m is None for m in moves):
            return
        req.T_base_target = req.jog_world_m = req.jog_rot_world_rad = req.joints_rad = None
        self.state.notify("Master moved by hand", "a real master arm drives the slave: guide it")
        self.state.master_target_version += 1  # the gizmo back on the master

    def _record(self) -> None:
        what = self._record_pending
        if what is None:
            return
        rec = self.recording
        if what in ("stop", "discard"):
            if rec.sink is not None and self.session.step_index % POLICY_EVERY != 0:
                return  # end on a policy tick too: whole 10 Hz / 500 Hz / 1 kHz grids
            self._record_pending = None
            if rec.sink is None:
                return
            rec.end(keep=what == "stop", success=self.world.success())
            self.session.sink = None
            return
        if rec.busy and rec.sink is None:
            return  # the previous episode is still being saved: start right after
        if rec.sink is not None:
            self._record_pending = None
            return
        if self.cameras is None or self.session.step_index % POLICY_EVERY != 0:
            return  # begin on a policy tick, once the cameras are calibrated
        self._record_pending = None
        try:
            self.session.sink = rec.begin(
                self.world, self.cameras, self.session.t_ns, operator=self._operator, **self._meta
            )
            self._meta = {}
        except Exception as exc:  # a recorder that cannot open a file must not kill physics
            log.exception("cannot start recording")
            self.state.notify("Recording not started", str(exc))

    # ---- loop --------------------------------------------------------------------------------
    def run(self) -> None:
        t_wall0, i0 = time.perf_counter(), self.session.step_index
        while not self.state.stop.is_set():
            with self.state.lock:
                req = self.state.take_requests()
                generation = self.generation
                self._apply(req)
                if self.generation != generation:
                    t_wall0, i0 = time.perf_counter(), 0
                self._record()
                if self.recording.sink is None and self.session.sink is not None:
                    self.session.sink = None  # ended elsewhere (disconnect, scenario change)
                hold = self._should_hold()
                if not hold:
                    if self.held.is_set():  # resumed: pace from now, do not sprint to catch up
                        self.held.clear()
                        t_wall0, i0 = time.perf_counter(), self.session.step_index
                        c = self.session.counts  # and rates over the time it ran, not held
                        self._rates = (t_wall0, c["master"], c["command"])
                    for _ in range(STEPS_PER_SLICE):
                        self.session.step()
                        if self.session.sink is not None and self.session.step_index % 10 == 0:
                            self._record()
            if hold:
                if not self.held.is_set():
                    self.held.set()
                    self._publish(force=True)  # the page shows the bench held at once
                time.sleep(HOLD_POLL_S)
                continue
            sim = (self.session.step_index - i0) * 1e-3
            ahead = sim - (time.perf_counter() - t_wall0)
            if ahead > 0:
                time.sleep(ahead)
            elif ahead < -MAX_LAG_S:
                t_wall0, i0 = time.perf_counter(), self.session.step_index
            self._publish()
        self.recording.end(keep=True, wait=True, success=self.world.success())

    def _should_hold(self) -> bool:
        """(lock held) hold the bench: hidden, and no episode recording or asked for."""
        return (
            self.state.bench_hidden.is_set()
            and self.recording.sink is None
            and self._record_pending is None
        )

    def _publish(self, *, force: bool = False) -> None:
        t, masters, commands = self._rates
        now = time.perf_counter()
        if now - t < 0.5 and not force:
            return
        self._say_arm_lost()
        c = self.session.counts
        held = self.held.is_set()  # forced only as the hold begins: no rate to divide then
        master_hz = 0.0 if held else (c["master"] - masters) / (now - t)
        slave_hz = 0.0 if held else (c["command"] - commands) / (now - t)
        self._rates = (now, c["master"], c["command"])
        if master_hz < 0 or slave_hz < 0:  # a new session restarted the counts
            return
        sink = self.recording.sink
        ep_s = (self.session.t_ns - sink.t0_ns) / 1e9 if sink is not None else 0.0
        rec_state = (
            "recording"
            if sink is not None
            else "waiting"
            if self._record_pending == "start"
            else "saving"
            if self.recording.busy
            else "idle"
        )
        w = self.world
        nearest_m, pair = self._nearest_obstacle()
        self.state.update_status(
            sim_time_s=self.session.t_ns / 1e9,
            rtf=slave_hz / 1000.0,
            master_hz=master_hz,
            slave_hz=slave_hz,
            recording=rec_state,
            episode_s=ep_s,
            scenario=w.scenario.name,
            variant=w.scenario.variant,
            prompt=w.scenario.prompt,
            lighting=w.config.lighting,
            gripper_closed=self.session.master.gripper_closed,
            task_done=w.success(),
            safety_filter=self.session.follower is not None,
            filter_interventions=(
                0 if self.session.follower is None else self.session.follower.interventions
            ),
            nearest_obstacle_m=nearest_m,
            nearest_pair=pair,
            touching=self._touching(),
            generation=self.generation,
            held=held,
            clutch_engaged=self._engaged,
        )

    def _nearest_obstacle(self) -> tuple[float, str]:
        """The slave's distance to its nearest obstacle [m] and that pair, by the safety
        filter's model of this world (exact distances on the robot's collision meshes)."""
        if self._distance is None or self._distance[0] != self.generation:
            self._distance = (self.generation, scenario_filter(self.world))
        f = self._distance[1]
        h = f.barrier_values(self.world.slave_q())
        i, k = np.unravel_index(int(np.argmin(h)), h.shape)
        return float(h[i, k]), f"{f.part_names[i]} / {f.primitives[k].name}"

    def _touching(self) -> str:
        """What the slave touches now (MuJoCo's contacts), for the status bar."""
        if self._clearance is None or self._clearance[0] != self.generation:
            self._clearance = (self.generation, Clearance(self.world))
        touches = self._clearance[1].touches(self.world.data)
        pairs = sorted({(t.slave_geom.rsplit("/", 1)[-1], t.other, t.obstacle) for t in touches})
        text = [f"{a} / {b}" + (" (obstacle)" if o else "") for a, b, o in pairs[:3]]
        return ", ".join(text) + (" ..." if len(pairs) > 3 else "")

    def T_world_master_base(self) -> np.ndarray:
        """(lock held) the master's base in the world frame."""
        return self.world.T_world_body(self.world.master.base_body)
