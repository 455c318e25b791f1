"""The three views the policy sees: RGB and depth from the side RGB-D camera, LWIR thermal.

One offscreen GL context renders, per frame, two passes: the RGB-D camera (colour + depth
buffer) and the thermal camera in segmentation mode (which geom each pixel sees, + depth). The
thermal pass turns geom ids into surface temperature and emissivity (`thermal.py` does the
image formation), so glass and mirrors are opaque in LWIR by construction, and the mirror's
virtual image (an RGB-only geom group) never reaches the thermal view.

Outputs are (H, W, 3) uint8 views, 224x224 by default, plus raw depth [m] (clipped to 5 m,
Turbo colour map as in the paper) and the raw thermal reading [degC]. `dim` lighting scales
RGB brightness with low-light sensor noise; thermal and depth are unchanged (paper protocol).
Camera frames: `T_world_camera` in the OpenCV convention (x right, y down, z forward).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import mujoco
import numpy as np

from recorder.metadata import LIGHTINGS
from studio.errors import StudioInputError
from studio.sim import groups
from studio.sim.scene import RGBD_CAMERA, THERMAL_CAMERA, World
from studio.sim.thermal import ThermalCameraConfig, image_from_radiance, scene_radiance

DEPTH_CLIP_M = 5.0
ROBOT_SURFACE_C_ABOVE_AMBIENT = 3.0  # motors and electronics keep the links a little warm
DEFAULT_EMISSIVITY = 0.9
DIM_BRIGHTNESS = 0.12
_CV_FROM_GL = np.diag([1.0, -1.0, -1.0])  # MuJoCo camera (x right, y up, -z fwd) -> OpenCV


@dataclass(frozen=True)
class SensorConfig:
    image_size: int = 224
    camera_fps: float = 30.0
    lighting: str = "normal"
    thermal: ThermalCameraConfig = field(default_factory=ThermalCameraConfig)

    def __post_init__(self) -> None:
        if not 32 <= self.image_size <= 640:
            raise StudioInputError(f"image_size must be in [32, 640] px, got {self.image_size}")
        if self.lighting not in LIGHTINGS:
            raise StudioInputError(
                f"Unknown lighting {self.lighting!r}; available: {list(LIGHTINGS)}"
            )


@dataclass(frozen=True)
class Frames:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth_rgb: np.ndarray  # (H, W, 3) uint8, Turbo
    thermal_rgb: np.ndarray  # (H, W, 3) uint8, Iron / Rainbow
    depth_m: np.ndarray  # (H, W) float32, clipped to 5 m
    thermal_c: np.ndarray  # (H, W) float32, aligned with thermal_rgb


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of an output view and its pose."""

    K: np.ndarray  # (3, 3)
    width: int
    height: int
    T_world_camera: np.ndarray  # (4, 4), OpenCV convention


def _intrinsics(width: int, height: int, fovy_deg: float) -> np.ndarray:
    f = (height / 2) / np.tan(np.deg2rad(fovy_deg) / 2)
    return np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])


def turbo(depth_m: np.ndarray) -> np.ndarray:
    u8 = np.round(np.clip(depth_m, 0.0, DEPTH_CLIP_M) * (255.0 / DEPTH_CLIP_M)).astype(np.uint8)
    return cv2.applyColorMap(u8, cv2.COLORMAP_TURBO)[..., ::-1]


def degrade_low_light(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Dim / night: brightness scaled to 12% with shot and read noise of a small sensor."""
    v = rgb.astype(np.float32) * (DIM_BRIGHTNESS / 255.0)
    sigma = np.sqrt(v * 0.004 + 0.006**2)
    v = v + sigma * rng.standard_normal(v.shape, dtype=np.float32)
    return np.clip(v * 255.0 + 0.5, 0, 255).astype(np.uint8)


class SensorRig:
    """Renders the three views of a `World`. Not thread-safe: use from one thread (the GL
    context is made current on construction and by `make_current`)."""

    def __init__(self, world: World, config: SensorConfig | None = None):
        self.world = world
        self.config = config or SensorConfig(
            lighting=world.config.lighting,
            thermal=ThermalCameraConfig(gain=world.config.thermal_gain),
        )
        model = world.model
        tc = self.config.thermal
        size = self.config.image_size
        self._gl = mujoco.GLContext(max(640, tc.native_width), max(480, tc.native_height))
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._scn = mujoco.MjvScene(model, maxgeom=4000)
        self._pert = mujoco.MjvPerturb()
        self._opt_rgb, self._opt_th = mujoco.MjvOption(), mujoco.MjvOption()
        for opt, visible in (
            (self._opt_rgb, groups.RGB_GROUPS),
            (self._opt_th, groups.THERMAL_GROUPS),
        ):
            opt.geomgroup[:] = [1 if g in visible else 0 for g in range(len(opt.geomgroup))]
            opt.sitegroup[:] = 0
        self._cams = {}
        for mount in (RGBD_CAMERA, THERMAL_CAMERA):
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = model.camera(mount.name).id
            self._cams[mount.name] = cam
        extent = model.stat.extent
        self._near, self._far = model.vis.map.znear * extent, model.vis.map.zfar * extent
        self._rgb_buf = np.zeros((size, size, 3), np.uint8)
        self._rgb_depth = np.zeros((size, size), np.float32)
        th, tw = tc.native_height, tc.native_width
        self._th_buf = np.zeros((th, tw, 3), np.uint8)
        self._th_depth = np.zeros((th, tw), np.float32)
        self._crop = ((tw - th) // 2, th)  # centred square crop of the native frame
        self._thermal_fovy = float(
            np.rad2deg(2 * np.arctan(np.tan(np.deg2rad(tc.hfov_deg) / 2) * th / tw))
        )
        self._seg_lut: dict[tuple[str, int], np.ndarray] = {}
        self._init_thermal_tables()

    def make_current(self) -> None:
        self._gl.make_current()

    def close(self) -> None:
        self._ctx.free()
        self._gl.free()

    # --- thermal surfaces -------------------------------------------------------------------
    def _init_thermal_tables(self) -> None:
        model, scenario = self.world.model, self.world.scenario
        amb = scenario.ambient_c
        n = model.ngeom
        self._geom_c = np.full(n + 1, amb, np.float32)  # index n: background (room at ambient)
        self._geom_eps = np.full(n + 1, DEFAULT_EMISSIVITY, np.float32)
        self._geom_eps[n] = 1.0
        for gid in range(n):
            body = model.body(model.geom_bodyid[gid]).name
            if body.startswith("slave/"):
                self._geom_c[gid] = amb + ROBOT_SURFACE_C_ABOVE_AMBIENT
        self._field_geoms: dict[int, str] = {}
        for name, surface in scenario.thermal_surfaces().items():
            gid = model.geom(name).id
            self._geom_c[gid], self._geom_eps[gid] = surface.temperature_c, surface.emissivity
            if scenario.surface_field_c(np.zeros((1, 2)), name) is not None:
                self._field_geoms[gid] = name
        # Radiance and its slope per geom (surfaces of one temperature); field pixels are
        # computed per pixel in `render_thermal`.
        self._geom_L, self._geom_dB = scene_radiance(
            self._geom_c, self._geom_eps, ambient_c=amb, band_um=self.config.thermal.band_um
        )

    # --- rendering ------------------------------------------------------------------------------
    def _render(
        self,
        data: mujoco.MjData,
        camera: str,
        opt: mujoco.MjvOption,
        rgb: np.ndarray,
        depth: np.ndarray,
        segment: bool,
        *,
        read_depth: bool = True,
    ) -> None:
        scn = self._scn
        mujoco.mjv_updateScene(
            self.world.model,
            data,
            opt,
            self._pert,
            self._cams[camera],
            mujoco.mjtCatBit.mjCAT_ALL,
            scn,
        )
        scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segment
        scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segment
        h, w = depth.shape
        viewport = mujoco.MjrRect(0, 0, w, h)
        mujoco.mjr_render(viewport, scn, self._ctx)
        mujoco.mjr_readPixels(rgb, depth if read_depth else None, viewport, self._ctx)

    def _linear_depth(self, buf: np.ndarray) -> np.ndarray:
        near, far = np.float32(self._near), np.float32(self._far)
        return np.flipud(near / (np.float32(1.0) - buf * (np.float32(1.0) - near / far)))

    def _segment_ids(self, seg_rgb: np.ndarray, camera: str) -> np.ndarray:
        """(H, W) geom id per pixel (model.ngeom for background), image rows top-down."""
        scn = self._scn
        lut = self._seg_lut.get((camera, scn.ngeom))
        last = scn.geoms[scn.ngeom - 1] if scn.ngeom else None
        if lut is None or (last is not None and lut[last.segid + 1] != last.objid):
            # The scene lists the same geoms in the same order while the visible groups do not
            # change, so the segment-id table is built once (checked on the last geom).
            lut = np.full(scn.ngeom + 1, self.world.model.ngeom, np.int32)
            for i in range(scn.ngeom):
                g = scn.geoms[i]
                if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.segid >= 0:
                    lut[g.segid + 1] = g.objid
            self._seg_lut[(camera, scn.ngeom)] = lut
        if scn.ngeom < 255:  # ids 1..ngeom fit the red byte (IDCOLOR: r | g << 8 | b << 16)
            return np.flipud(lut[np.minimum(seg_rgb[..., 0], scn.ngeom)])
        seg = seg_rgb.astype(np.int32)
        seg = seg[..., 0] + (seg[..., 1] << 8) + (seg[..., 2] << 16)
        return np.flipud(lut[np.clip(seg, 0, scn.ngeom)])

    def render_rgbd(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3) uint8 and depth [m] (H, W) of the RGB-D camera, before dimming."""
        self._render(data, RGBD_CAMERA.name, self._opt_rgb, self._rgb_buf, self._rgb_depth, False)
        depth = np.minimum(self._linear_depth(self._rgb_depth), DEPTH_CLIP_M).astype(np.float32)
        return np.flipud(self._rgb_buf).copy(), depth

    def render_thermal_native(
        self, data: mujoco.MjData, *, with_depth: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Per-pixel geom ids and (if asked) depth [m] at the thermal camera's native
        resolution. Reading the depth buffer back costs ~1 ms, so it is skipped when no
        surface has a temperature field that needs the pixels' world positions."""
        self._render(
            data,
            THERMAL_CAMERA.name,
            self._opt_th,
            self._th_buf,
            self._th_depth,
            True,
            read_depth=with_depth,
        )
        ids = self._segment_ids(self._th_buf, THERMAL_CAMERA.name)
        return ids, (self._linear_depth(self._th_depth) if with_depth else None)

    def _to_view(self, native: np.ndarray, interpolation: int) -> np.ndarray:
        x0, side = self._crop
        size = self.config.image_size
        return cv2.resize(native[:, x0 : x0 + side], (size, size), interpolation=interpolation)

    def render_thermal(
        self, data: mujoco.MjData, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Thermal pseudo-colour (H, W, 3) uint8 and reading [degC] (H, W) of the state `data`."""
        ids, depth = self.render_thermal_native(data, with_depth=bool(self._field_geoms))
        L, dB = self._geom_L[ids], self._geom_dB[ids]
        amb = self.world.scenario.ambient_c
        for gid, name in self._field_geoms.items():
            mask = ids == gid
            if mask.any():
                assert depth is not None
                xy = self._world_points(data, depth, mask)[:, :2]
                field_c = self.world.scenario.surface_field_c(xy, name)
                assert field_c is not None
                eps = np.full(len(field_c), self._geom_eps[gid], np.float32)
                L[mask], dB[mask] = scene_radiance(
                    field_c, eps, ambient_c=amb, band_um=self.config.thermal.band_um
                )
        x0, side = self._crop
        img = image_from_radiance(
            L,
            dB,
            ambient_c=amb,
            config=self.config.thermal,
            rng=rng,
            crop=(slice(None), slice(x0, x0 + side)),
        )
        size = (self.config.image_size,) * 2
        return (
            cv2.resize(img.rgb, size, interpolation=cv2.INTER_LINEAR),
            cv2.resize(img.temperature_c, size, interpolation=cv2.INTER_LINEAR),
        )

    def _world_points(self, data: mujoco.MjData, depth: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """World points (N, 3) of the masked native thermal pixels from their depth."""
        h, w = depth.shape
        K = _intrinsics(w, h, self._thermal_fovy)
        v, u = np.nonzero(mask)
        z = depth[v, u]
        pts_cv = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], axis=1)
        T = self.camera_pose(THERMAL_CAMERA.name, data)
        return pts_cv @ T[:3, :3].T + T[:3, 3]

    def render(self, data: mujoco.MjData, frame_index: int = 0) -> Frames:
        """All three views of the state `data`; `frame_index` seeds the sensor noise."""
        seed = self.world.config.seed
        rgb, depth = self.render_rgbd(data)
        if self.config.lighting == "dim":
            rgb = degrade_low_light(rgb, np.random.default_rng([seed, frame_index, 1]))
        thermal_rgb, thermal_c = self.render_thermal(
            data, np.random.default_rng([seed, frame_index, 2])
        )
        return Frames(
            rgb=rgb,
            depth_rgb=turbo(depth),
            thermal_rgb=thermal_rgb,
            depth_m=depth,
            thermal_c=thermal_c,
        )

    # --- calibration ----------------------------------------------------------------------------
    def camera_pose(self, camera: str, data: mujoco.MjData | None = None) -> np.ndarray:
        """`T_world_camera` (OpenCV convention) in the state `data` (default: the world's)."""
        cam = self.world.model.camera(camera)
        data = self.world.data if data is None else data
        T = np.eye(4)
        T[:3, :3] = data.cam(cam.id).xmat.reshape(3, 3) @ _CV_FROM_GL
        T[:3, 3] = data.cam(cam.id).xpos
        return T

    def cameras(self) -> dict[str, CameraModel]:
        """Calibration of the output views: 'rgb' (also 'depth') and 'thermal'."""
        size = self.config.image_size
        tc = self.config.thermal
        K_th = _intrinsics(tc.native_width, tc.native_height, self._thermal_fovy)
        x0, side = self._crop
        s = size / side
        K_view = np.array(
            [
                [K_th[0, 0] * s, 0, (K_th[0, 2] - x0 + 0.5) * s - 0.5],
                [0, K_th[1, 1] * s, (K_th[1, 2] + 0.5) * s - 0.5],
                [0, 0, 1.0],
            ]
        )
        rgb = CameraModel(
            _intrinsics(size, size, RGBD_CAMERA.fovy_deg),
            size,
            size,
            self.camera_pose(RGBD_CAMERA.name),
        )
        return {
            "rgb": rgb,
            "depth": rgb,
            "thermal": CameraModel(K_view, size, size, self.camera_pose(THERMAL_CAMERA.name)),
        }

    def geom_ids(self, data: mujoco.MjData, view: str) -> np.ndarray:
        """(H, W) geom id visible at each pixel of an output view (model.ngeom = background)."""
        if view == "thermal":
            ids, _ = self.render_thermal_native(data, with_depth=False)
            return self._to_view(ids, cv2.INTER_NEAREST)
        self._render(data, RGBD_CAMERA.name, self._opt_rgb, self._rgb_buf, self._rgb_depth, True)
        return self._segment_ids(self._rgb_buf, RGBD_CAMERA.name)
