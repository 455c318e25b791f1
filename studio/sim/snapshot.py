"""One still of a scenario: the three views, their raw arrays, masks and meta.json.

Masks are visible-pixel masks per view (an object not visible in a view has no entry there);
`center_px` projects the object's centre even when it is occluded (the buried target).
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from studio.errors import StudioError
from studio.sim.scene import World, WorldConfig
from studio.sim.sensors import CameraModel, Frames, SensorRig

log = logging.getLogger(__name__)
VIEWS = ("rgb", "thermal", "depth")


def _project(camera: CameraModel, p_world: np.ndarray) -> list[float]:
    T_camera_world = np.linalg.inv(camera.T_world_camera)
    p = T_camera_world[:3, :3] @ p_world + T_camera_world[:3, 3]
    uvw = camera.K @ p
    return [float(uvw[0] / uvw[2]), float(uvw[1] / uvw[2])]


def _check_writable(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise StudioError(
            f"Output directory {str(out)!r} is not writable ({exc.strerror}); "
            "pass a writable --out DIR"
        ) from None


def _write_png(path: Path, rgb: np.ndarray) -> None:
    img = rgb[..., ::-1] if rgb.ndim == 3 else rgb
    if not cv2.imwrite(str(path), img):
        raise StudioError(f"Could not write {str(path)!r}")


def take_snapshot(config: WorldConfig, out: Path) -> dict[str, Any]:
    """Render `config`'s initial state into `out`; returns the meta dict written to meta.json."""
    _check_writable(out)
    world = World(config)
    rig = SensorRig(world)
    try:
        frames: Frames = rig.render(world.data, frame_index=0)
        ids = {
            "rgb": rig.geom_ids(world.data, "rgb"),
            "thermal": rig.geom_ids(world.data, "thermal"),
        }
        ids["depth"] = ids["rgb"]
        cameras = rig.cameras()
    finally:
        rig.close()
    (out / "masks").mkdir(exist_ok=True)
    _write_png(out / "rgb.png", frames.rgb)
    _write_png(out / "thermal.png", frames.thermal_rgb)
    _write_png(out / "depth.png", frames.depth_rgb)
    np.save(out / "thermal_celsius.npy", frames.thermal_c.astype(np.float32))
    np.save(out / "depth_m.npy", frames.depth_m.astype(np.float32))

    model, data, scenario = world.model, world.data, world.scenario
    objects: dict[str, Any] = {}
    for obj in scenario.objects():
        gids = [model.geom(g).id for g in obj.geoms]
        centre = (
            data.body(obj.center_body).xpos.copy()
            if obj.center_body
            else np.asarray(obj.center_world)
        )
        views: dict[str, Any] = {}
        for view in VIEWS:
            mask = np.isin(ids[view], gids)
            cam = cameras[view]
            entry: dict[str, Any] = {"center_px": _project(cam, centre)}
            if mask.any():
                v, u = np.nonzero(mask)
                rel = f"masks/{view}_{obj.name}.png"
                _write_png(out / rel, (mask * 255).astype(np.uint8))
                entry.update(
                    bbox=[int(u.min()), int(v.min()), int(u.max()) + 1, int(v.max()) + 1], mask=rel
                )
            if mask.any() or obj.hidden_by_design:
                views[view] = entry
        objects[obj.name] = {"temperature_c": obj.temperature_c, "views": views}

    meta = {
        "scenario": scenario.name,
        "seed": config.seed,
        "variant": scenario.variant,
        "lighting": config.lighting,
        "prompt": scenario.prompt,
        "ambient_c": scenario.ambient_c,
        "end_effector": scenario.end_effector,
        "image_size": int(frames.rgb.shape[0]),
        "objects": objects,
        "cameras": {
            name: {
                "K": cam.K.tolist(),
                "width": cam.width,
                "height": cam.height,
                "T_world_camera": cam.T_world_camera.tolist(),
                "convention": "opencv",
            }
            for name, cam in cameras.items()
            if name != "depth"
        },
        "constraints": [p.as_dict() for p in scenario.constraints()],
    }
    tmp = out / ".meta.json.tmp"
    tmp.write_text(json.dumps(meta, indent=2))
    os.replace(tmp, out / "meta.json")
    log.info("snapshot of %s (seed %d) written to %s", scenario.name, config.seed, out)
    return meta
