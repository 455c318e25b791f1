"""What the studio's threads share: requests from the page, and status for the page.

One lock guards everything here (`StudioState.lock`); the physics thread also holds it while it
steps, so a snapshot taken under it is always between two physics steps. Viser callbacks only
call the `request_*` methods; the physics thread `take_requests()` between steps. Getters
return copies.
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from studio.sim.scene import WorldConfig


@dataclass(frozen=True)
class Notice:
    """A message for one client (client_id) or for every client (None)."""

    title: str
    body: str
    client_id: int | None = None
    color: str = "red"


@dataclass(frozen=True)
class Takeover:
    """A policy rollout handed to the operator (the Replay tab's Take over): its world as it is
    now, the slave's last set point, and what the correction episode says it corrects."""

    world: Any  # studio.sim.scene.World, stepped by the physics thread from now on
    start_q: np.ndarray  # (7,) [rad]
    checkpoint: str
    corrects: str


@dataclass
class Requests:
    """Changes asked for by the controlling client since the physics thread last looked."""

    world: WorldConfig | None = None
    takeover: Takeover | None = None  # a replay's world onto the bench, recorded as a correction
    T_base_target: np.ndarray | None = None  # master TCP target, master base frame (4, 4) [m]
    joints_rad: np.ndarray | None = None  # (7,) master joints set directly
    jog_world_m: np.ndarray | None = None  # (3,) keyboard jog of the master target, world [m]
    jog_rot_world_rad: np.ndarray | None = None  # (3,) its rotation, axis-angle, world axes
    gripper_closed: bool | None = None
    safety_filter: bool | None = None  # the CBF-QP filter between master and slave on / off
    clutch_engaged: bool | None = None  # False: the inputs let go of the master's target
    record: str | None = None  # "start", "stop" or "discard"
    operator: str = "browser"


@dataclass(frozen=True)
class Status:
    """What the status bar shows. Rates are per wall-clock second [Hz]."""

    sim_time_s: float = 0.0
    rtf: float = 0.0
    master_hz: float = 0.0
    slave_hz: float = 0.0
    pane_fps: float = 0.0
    recording: str = "idle"  # idle, waiting, recording, saving
    episode_s: float = 0.0
    scenario: str = ""
    variant: str = ""
    prompt: str = ""
    lighting: str = "normal"
    gripper_closed: bool = False
    task_done: bool = False  # the scenario's own success predicate holds now
    safety_filter: bool = False  # the CBF-QP filter is between master and slave
    filter_interventions: int = 0  # master readings it changed since it was switched on
    # the slave's nearest obstacle by the filter's model (its collision meshes, exact) [m]
    nearest_obstacle_m: float = float("inf")
    nearest_pair: str = ""  # "robot part / obstacle"
    touching: str = ""  # "slave geom / what it touches", MuJoCo's contacts now
    generation: int = 0
    held: bool = False  # the bench holds its clock while the 3D view shows something else
    clutch_engaged: bool = True  # the jog keys, pads and gizmo move the master's target


@dataclass
class StudioState:
    lock: threading.Lock = field(default_factory=threading.Lock)
    requests: Requests = field(default_factory=Requests)
    status: Status = field(default_factory=Status)
    notices: queue.Queue[Notice] = field(default_factory=queue.Queue)
    stop: threading.Event = field(default_factory=threading.Event)
    dataset_changed: threading.Event = field(default_factory=threading.Event)
    # set while the 3D view shows something other than the bench (an episode, a replay): the
    # physics and sensor threads then hold (`PhysicsThread.held`) unless an episode is recording
    bench_hidden: threading.Event = field(default_factory=threading.Event)
    # what the physics thread publishes for the sensor thread (under lock)
    master_target_version: int = 0

    # ---- requests (viser callbacks) ----------------------------------------------------------
    def request_world(self, config: WorldConfig) -> None:
        with self.lock:
            self.requests.world = config

    def request_takeover(self, takeover: Takeover) -> None:
        with self.lock:
            self.requests.takeover = takeover

    def request_target(self, T_base_target: np.ndarray) -> None:
        with self.lock:
            self.requests.T_base_target = np.array(T_base_target, dtype=float)

    def request_jog(
        self, delta_world_m: np.ndarray, rot_world_rad: np.ndarray | None = None
    ) -> None:
        """Move the master's target by `delta_world_m` and turn it about its own point by
        `rot_world_rad` (axis-angle; both in world axes); repeats add up."""
        with self.lock:
            r = self.requests
            d = np.array(delta_world_m, dtype=float)
            r.jog_world_m = d if r.jog_world_m is None else r.jog_world_m + d
            if rot_world_rad is not None:
                w = np.array(rot_world_rad, dtype=float)
                r.jog_rot_world_rad = w if r.jog_rot_world_rad is None else r.jog_rot_world_rad + w

    def request_joints(self, q_rad: np.ndarray) -> None:
        with self.lock:
            self.requests.joints_rad = np.array(q_rad, dtype=float)

    def request_gripper(self, closed: bool) -> None:
        with self.lock:
            self.requests.gripper_closed = bool(closed)

    def request_safety_filter(self, on: bool) -> None:
        with self.lock:
            self.requests.safety_filter = bool(on)

    def request_clutch(self, engaged: bool) -> None:
        with self.lock:
            self.requests.clutch_engaged = bool(engaged)

    def toggle_clutch(self) -> None:
        """Open an engaged clutch or engage an open one (a pending change counts)."""
        with self.lock:
            r = self.requests
            now = self.status.clutch_engaged if r.clutch_engaged is None else r.clutch_engaged
            r.clutch_engaged = not now

    def request_record(self, what: str, *, operator: str = "browser") -> None:
        if what not in ("start", "stop", "discard"):
            raise ValueError(f"record request {what!r}; accepted: start, stop, discard")
        with self.lock:
            self.requests.record = what
            self.requests.operator = operator

    def take_requests(self) -> Requests:
        """(physics thread, lock held by the caller) the pending requests, cleared."""
        taken, self.requests = self.requests, Requests(operator=self.requests.operator)
        return taken

    # ---- status (physics / sensor threads) ---------------------------------------------------
    def update_status(self, **changes: object) -> None:
        with self.lock:
            self.status = replace(self.status, **changes)  # type: ignore[arg-type]

    def get_status(self) -> Status:
        with self.lock:
            return self.status

    def notify(self, title: str, body: str, *, client_id: int | None = None, color: str = "red"):
        self.notices.put(Notice(title, body, client_id, color))
