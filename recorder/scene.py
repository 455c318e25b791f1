"""`/robot`: the slave arm's meshes on its link frames, as a `foxglove.SceneUpdate`.

One entity per link frame (`frame_locked`, so it follows that frame on `/tf`), each part a
`ModelPrimitive` holding a binary STL in the link frame's coordinates [m] and its colour.
Written once at the start of an episode (a viewer that seeks gets the latest message of a
topic, so one is enough); Foxglove's 3D panel then draws the arm moving with `/tf`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.ModelPrimitive_pb2 import ModelPrimitive
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

from recorder.messages import SceneSample

STL_MEDIA_TYPE = "model/stl"
_TRIANGLE = np.dtype(
    [("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")]
)  # binary STL: 50 bytes per triangle


@dataclass(frozen=True)
class MeshPart:
    """A triangle mesh drawn in `frame_id`: vertices (V, 3) [m], faces (F, 3), rgba in [0, 1]."""

    frame_id: str
    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple[float, float, float, float]


def stl_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """A binary STL of the mesh (normals from the winding)."""
    tri = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)]  # (F, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    rec = np.zeros(len(tri), _TRIANGLE)
    rec["normal"], rec["v"] = n, tri
    header = b"safenight robot mesh".ljust(80, b" ")
    return header + np.uint32(len(tri)).tobytes() + rec.tobytes()


def stl_triangles(data: bytes) -> np.ndarray:
    """(F, 3, 3) triangles of a binary STL."""
    (count,) = np.frombuffer(data[80:84], "<u4")
    return np.frombuffer(data[84:], _TRIANGLE, count=int(count))["v"].astype(np.float64)


def encode_scene(t_ns: int, parts: Sequence[MeshPart]) -> bytes:
    stamp = Timestamp(seconds=t_ns // 1_000_000_000, nanos=t_ns % 1_000_000_000)
    by_frame: dict[str, list[MeshPart]] = {}
    for part in parts:
        by_frame.setdefault(part.frame_id, []).append(part)
    identity = Pose(position=Vector3(x=0, y=0, z=0), orientation=Quaternion(x=0, y=0, z=0, w=1))
    entities = []
    for frame, frame_parts in by_frame.items():
        models = [
            ModelPrimitive(
                pose=identity,
                scale=Vector3(x=1, y=1, z=1),
                color=Color(r=p.rgba[0], g=p.rgba[1], b=p.rgba[2], a=p.rgba[3]),
                override_color=True,
                media_type=STL_MEDIA_TYPE,
                data=stl_bytes(p.vertices, p.faces),
            )
            for p in frame_parts
        ]
        entities.append(
            SceneEntity(timestamp=stamp, frame_id=frame, id=frame, frame_locked=True, models=models)
        )
    return SceneUpdate(entities=entities).SerializeToString()


def decode_scene(t_ns: int, data: bytes) -> SceneSample:
    msg = SceneUpdate.FromString(data)
    return SceneSample(
        t_ns,
        {
            e.frame_id: (len(e.models), sum(len(stl_triangles(m.data)) for m in e.models))
            for e in msg.entities
        },
    )
