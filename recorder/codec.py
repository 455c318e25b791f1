"""Encode sink inputs to MCAP message bytes and decode them back to `recorder.messages` types."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

from recorder import topics
from recorder.errors import EpisodeFileError
from recorder.messages import (
    ActionSample,
    CalibrationSample,
    ImageSample,
    JointSample,
    RawSample,
    SafetySample,
    Sample,
    TransformsSample,
)
from recorder.proto import Action, SafetyFilter
from recorder.scene import decode_scene

RAW_ENCODING = "32FC1"  # RecorderConfig(raw_format="float32"): lossless
DEPTH_ENCODING = "16UC1"  # depth in mm, the ROS / RealSense / Foxglove depth convention
TEMPERATURE_ENCODING = "mono16"  # temperature in 1/64 K, as the TC001 reports it
KELVIN_COUNTS = 64.0


def _stamp(t_ns: int) -> Timestamp:
    return Timestamp(seconds=t_ns // 1_000_000_000, nanos=t_ns % 1_000_000_000)


def encode_joints(
    t_ns: int,
    position: np.ndarray,
    gripper: float,
    velocity: np.ndarray | None = None,
    effort: np.ndarray | None = None,
) -> bytes:
    joints = []
    for i, name in enumerate(topics.ARM_JOINTS):
        js = JointState(name=name, position=float(position[i]))
        if velocity is not None:
            js.velocity = float(velocity[i])
        if effort is not None:
            js.effort = float(effort[i])
        joints.append(js)
    joints.append(JointState(name=topics.GRIPPER_JOINT, position=float(gripper)))
    return JointStates(timestamp=_stamp(t_ns), joints=joints).SerializeToString()


def encode_image(t_ns: int, frame_id: str, rgb: np.ndarray, fmt: str, jpeg_quality: int) -> bytes:
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    if fmt == "jpeg":
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
    else:
        ok, buf = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise ValueError(f"could not encode a {rgb.shape} image as {fmt}")
    msg = CompressedImage(timestamp=_stamp(t_ns), frame_id=frame_id, data=buf.tobytes(), format=fmt)
    return msg.SerializeToString()


def _to_uint16(topic: str, values: np.ndarray) -> tuple[str, np.ndarray]:
    """The 16-bit form the real sensors deliver: depth in mm (RealSense; 0 = no reading),
    temperature in 1/64 K (the TC001's raw counts; 0 .. 1023.98 K)."""
    v = np.asarray(values, dtype=np.float64)
    if topic == topics.DEPTH_METERS:
        mm = np.where(np.isfinite(v) & (v > 0), np.round(v * 1000.0), 0.0)
        return DEPTH_ENCODING, np.clip(mm, 0, 65535).astype("<u2")
    counts = np.round((np.nan_to_num(v, nan=-273.15) + 273.15) * KELVIN_COUNTS)
    return TEMPERATURE_ENCODING, np.clip(counts, 0, 65535).astype("<u2")


def encode_raw(t_ns: int, topic: str, frame_id: str, values: np.ndarray, fmt: str) -> bytes:
    """fmt "uint16" (the sensors' own 16-bit form) or "float32" (lossless 32FC1)."""
    h, w = values.shape
    if fmt == "uint16":
        encoding, a = _to_uint16(topic, values)
    else:
        encoding, a = RAW_ENCODING, np.ascontiguousarray(values, dtype="<f4")
    msg = RawImage(
        timestamp=_stamp(t_ns),
        frame_id=frame_id,
        width=w,
        height=h,
        encoding=encoding,
        step=w * a.itemsize,
        data=a.tobytes(),
    )
    return msg.SerializeToString()


def encode_calibration(t_ns: int, frame_id: str, K: np.ndarray, width: int, height: int) -> bytes:
    k = [float(v) for v in np.asarray(K, dtype=float).reshape(9)]
    P = [k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0]
    msg = CameraCalibration(
        timestamp=_stamp(t_ns),
        frame_id=frame_id,
        width=int(width),
        height=int(height),
        distortion_model="plumb_bob",
        D=[0.0] * 5,
        K=k,
        R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
        P=P,
    )
    return msg.SerializeToString()


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    qa = np.asarray(q)
    return qa / np.linalg.norm(qa)


def matrix_from_quat(q: Sequence[float]) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def encode_transforms(t_ns: int, transforms: Mapping[str, tuple[str, np.ndarray]]) -> bytes:
    out = []
    for child, (parent, T_parent_child) in transforms.items():
        q = quat_from_matrix(T_parent_child[:3, :3])
        p = T_parent_child[:3, 3]
        out.append(
            FrameTransform(
                timestamp=_stamp(t_ns),
                parent_frame_id=parent,
                child_frame_id=child,
                translation=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                rotation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
            )
        )
    return FrameTransforms(transforms=out).SerializeToString()


def encode_action(action: np.ndarray) -> bytes:
    a = [float(v) for v in action]
    return bytes(Action(translation=a[0:3], rotation=a[3:6], gripper=a[6]).SerializeToString())


def encode_safety(
    dq_nominal: np.ndarray,
    dq_safe: np.ndarray,
    intervened: bool,
    intervention: float,
    active_constraints: Sequence[str],
    physics: tuple[int, float, Sequence[str]] | None = None,
) -> bytes:
    msg = SafetyFilter(
        dq_nominal=[float(v) for v in dq_nominal],
        dq_safe=[float(v) for v in dq_safe],
        intervened=bool(intervened),
        intervention=float(intervention),
        active_constraints=[str(c) for c in active_constraints],
    )
    if physics is not None:
        steps, depth, touched = physics
        msg.violation_steps, msg.penetration_m = int(steps), float(depth)
        msg.touched.extend(str(t) for t in touched)
    return bytes(msg.SerializeToString())


# ---- decoding -------------------------------------------------------------------------------


def _joints(t_ns: int, data: bytes) -> JointSample:
    msg = JointStates.FromString(data)
    arm = [j for j in msg.joints if j.name != topics.GRIPPER_JOINT]
    grip = [j.position for j in msg.joints if j.name == topics.GRIPPER_JOINT]
    has_v = bool(arm) and arm[0].HasField("velocity")
    has_e = bool(arm) and arm[0].HasField("effort")
    return JointSample(
        t_ns=t_ns,
        position=np.array([j.position for j in arm]),
        gripper=float(grip[0]) if grip else 0.0,
        velocity=np.array([j.velocity for j in arm]) if has_v else None,
        effort=np.array([j.effort for j in arm]) if has_e else None,
    )


def decode_jpeg_or_png(data: bytes) -> np.ndarray:
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise EpisodeFileError("an image message does not decode as JPEG/PNG")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def _image(t_ns: int, data: bytes) -> ImageSample:
    msg = CompressedImage.FromString(data)
    return ImageSample(t_ns=t_ns, frame_id=msg.frame_id, image=decode_jpeg_or_png(msg.data))


def _raw(t_ns: int, data: bytes) -> RawSample:
    """Back to float32 [degC] / [m] whichever form the file holds."""
    msg = RawImage.FromString(data)
    if msg.encoding == RAW_ENCODING:
        values = np.frombuffer(msg.data, dtype="<f4").reshape(msg.height, msg.step // 4)
        return RawSample(t_ns=t_ns, frame_id=msg.frame_id, values=values[:, : msg.width].copy())
    if msg.encoding not in (DEPTH_ENCODING, TEMPERATURE_ENCODING):
        raise EpisodeFileError(
            f"raw image encoding {msg.encoding!r}; expected one of "
            f"{[RAW_ENCODING, DEPTH_ENCODING, TEMPERATURE_ENCODING]}"
        )
    counts = np.frombuffer(msg.data, dtype="<u2").reshape(msg.height, msg.step // 2)
    counts = counts[:, : msg.width].astype(np.float32)
    if msg.encoding == DEPTH_ENCODING:
        values = counts / np.float32(1000.0)
    else:
        values = counts / np.float32(KELVIN_COUNTS) - np.float32(273.15)
    return RawSample(t_ns=t_ns, frame_id=msg.frame_id, values=values)


def _calibration(t_ns: int, data: bytes) -> CalibrationSample:
    msg = CameraCalibration.FromString(data)
    K = np.array(msg.K, dtype=float).reshape(3, 3)
    return CalibrationSample(t_ns, msg.frame_id, K, int(msg.width), int(msg.height))


def _transforms(t_ns: int, data: bytes) -> TransformsSample:
    out: dict[str, tuple[str, np.ndarray]] = {}
    for tf in FrameTransforms.FromString(data).transforms:
        M = np.eye(4)
        r = tf.rotation
        M[:3, :3] = matrix_from_quat((r.x, r.y, r.z, r.w))
        M[:3, 3] = (tf.translation.x, tf.translation.y, tf.translation.z)
        out[tf.child_frame_id] = (tf.parent_frame_id, M)
    return TransformsSample(t_ns=t_ns, transforms=out)


def _legacy_json(data: bytes) -> bool:
    """A JSON message of a file from before the protobuf `safenight.*` messages: protobuf
    never starts with "{" (field 15, wire type 3, which these messages do not have)."""
    return data[:1] == b"{"


def _action(t_ns: int, data: bytes) -> ActionSample:
    if _legacy_json(data):
        d = json.loads(data)
        return ActionSample(t_ns, np.array([*d["translation"], *d["rotation"], d["gripper"]]))
    m = Action.FromString(data)
    return ActionSample(t_ns, np.array([*m.translation, *m.rotation, m.gripper]))


def _safety(t_ns: int, data: bytes) -> SafetySample:
    if not _legacy_json(data):
        m = SafetyFilter.FromString(data)
        return SafetySample(
            t_ns=t_ns,
            dq_nominal=np.array(m.dq_nominal),
            dq_safe=np.array(m.dq_safe),
            intervened=bool(m.intervened),
            intervention=float(m.intervention),
            active_constraints=tuple(m.active_constraints),
            violation_steps=int(m.violation_steps),
            penetration_m=float(m.penetration_m),
            touched=tuple(m.touched),
        )
    d = json.loads(data)
    return SafetySample(
        t_ns=t_ns,
        dq_nominal=np.array(d["dq_nominal"]),
        dq_safe=np.array(d["dq_safe"]),
        intervened=bool(d["intervened"]),
        intervention=float(d["intervention"]),
        active_constraints=tuple(d["active_constraints"]),
        violation_steps=int(d.get("violation_steps", 0)),
        penetration_m=float(d.get("penetration_m", 0.0)),
        touched=tuple(d.get("touched", ())),
    )


DECODERS: dict[str, Callable[[int, bytes], Any]] = {
    topics.SCHEMA_JOINT_STATES: _joints,
    topics.SCHEMA_COMPRESSED_IMAGE: _image,
    topics.SCHEMA_RAW_IMAGE: _raw,
    topics.SCHEMA_CALIBRATION: _calibration,
    topics.SCHEMA_TRANSFORMS: _transforms,
    topics.SCHEMA_ACTION: _action,
    topics.SCHEMA_SAFETY_FILTER: _safety,
    topics.SCHEMA_SCENE_UPDATE: decode_scene,
}


def decode(schema_name: str, t_ns: int, data: bytes) -> Sample:
    """Decode one message of a known schema; raises EpisodeFileError on an unknown one."""
    try:
        fn = DECODERS[schema_name]
    except KeyError:
        raise EpisodeFileError(
            f"unknown schema {schema_name!r}; known: {sorted(DECODERS)}"
        ) from None
    return fn(t_ns, data)  # type: ignore[no-any-return]
