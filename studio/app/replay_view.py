"""One side of the Replay tab: a rollout's scene (offset in the 3D view), its overlays, and the
history of its policy ticks for the scrubber and the intervention timeline.

Per tick (`ReplayTick`): the slave pose, each collision part's point closest to an obstacle and
its barrier value h = min over primitives [m], where the real arm touched an obstacle during the
tick (MuJoCo), the TCP, the policy's proposed EE delta vs the executed one, the binding
constraints, and the views. Used from the replay worker only (and the scrubber, which
re-shows a stored tick).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser

from policy.safety.filter import SafetyFilter
from studio.app.overlays import ConstraintSurfaces, SafetyOverlay
from studio.app.scene_view import SHOWN_GROUPS, SceneView
from studio.sim import groups
from studio.sim.scene import World


@dataclass(frozen=True)
class ReplayTick:
    t_s: float
    qpos: np.ndarray  # the whole world's qpos (objects too)
    centres_m: np.ndarray  # (G, 3) each part's closest point
    h_m: np.ndarray  # (G,)
    tcp_m: np.ndarray  # (3,)
    ee_nominal: np.ndarray  # (6,) [m, rad], base frame
    ee_executed: np.ndarray  # (6,)
    intervention_rad: float
    intervened: bool
    active: frozenset[str]
    rgb: np.ndarray | None
    thermal: np.ndarray | None
    touched_m: np.ndarray | None = None  # (k, 3) where the real arm was inside an obstacle


class ReplaySide:
    def __init__(
        self,
        server: viser.ViserServer,
        name: str,
        world: World,
        guard: SafetyFilter,
        *,
        offset_m: tuple[float, float, float],
        visible: bool,
    ) -> None:
        self.name, self.world, self.guard = name, world, guard
        root = f"/replay_{name}"
        shown = [g for g in SHOWN_GROUPS if g != groups.MASTER_VISUAL]
        self.view = SceneView(
            server, world.model, root=root, groups_shown=shown, offset_m=offset_m, visible=visible
        )
        self.label = server.scene.add_label(
            f"{root}/label", f"rollout {name}", position=(0.3, 0.0, 0.75)
        )
        self.constraints = ConstraintSurfaces(server, f"{root}/constraints", guard.primitives)
        self.overlay = SafetyOverlay(server, f"{root}/safety", len(guard.part_names))
        self.ticks: list[ReplayTick] = []
        self._data = world.data  # the rollout owns it; the scrubber writes only after the run
        self._tcp = world.slave.tcp_site

    def record(
        self,
        t_s: float,
        q: np.ndarray,
        result: object,
        filter_on: bool,
        frames: object,
        touched_m: np.ndarray | None = None,
    ) -> ReplayTick:
        """(worker, between rollout steps) one tick from a RolloutStep's fields."""
        r = result  # policy.safety.result.FilterResult
        points, h = self.guard.closest_points(np.asarray(q, dtype=float))
        executed = r.ee_delta_safe if filter_on else r.ee_delta_nominal  # type: ignore[attr-defined]
        tick = ReplayTick(
            t_s=t_s,
            qpos=self._data.qpos.copy(),
            centres_m=points,
            h_m=h,
            tcp_m=self._data.site(self._tcp).xpos.copy(),
            ee_nominal=np.array(r.ee_delta_nominal),  # type: ignore[attr-defined]
            ee_executed=np.array(executed),
            intervention_rad=float(r.intervention_rad) if filter_on else 0.0,  # type: ignore[attr-defined]
            intervened=bool(r.intervened and filter_on),  # type: ignore[attr-defined]
            active=frozenset(c.primitive for c in r.binding_constraints),  # type: ignore[attr-defined]
            rgb=getattr(frames, "rgb", None),
            thermal=getattr(frames, "thermal_rgb", None),
            touched_m=touched_m,
        )
        self.ticks.append(tick)
        return tick

    def show(self, tick: ReplayTick) -> None:
        """Draw a tick: the bodies (from its qpos), spheres by h, the two arrows, constraints."""
        import mujoco

        self._data.qpos[:] = tick.qpos
        mujoco.mj_kinematics(self.world.model, self._data)
        self.view.update(self._data)
        self.overlay.update(tick.centres_m, tick.h_m, tick.tcp_m, tick.ee_nominal, tick.ee_executed)
        self.overlay.touches(tick.touched_m if tick.touched_m is not None else np.zeros((0, 3)))
        self.constraints.highlight(tick.active)

    def tick_at(self, t_s: float) -> ReplayTick | None:
        if not self.ticks:
            return None
        i = int(np.searchsorted([k.t_s for k in self.ticks], t_s, side="right")) - 1
        return self.ticks[max(0, min(i, len(self.ticks) - 1))]

    def set_visible(self, visible: bool) -> None:
        self.view.visible = visible
        self.label.visible = visible

    def remove(self) -> None:
        self.view.remove()
