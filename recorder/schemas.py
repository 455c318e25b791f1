"""Schema payloads for the MCAP Schema records: protobuf descriptor sets and JSON schemas.

Foxglove and Rerun find a protobuf schema by its full name and a serialized
`google.protobuf.FileDescriptorSet` holding the message's .proto file and all its imports.
"""

from __future__ import annotations

import json
from functools import cache
from typing import Any

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf.descriptor import FileDescriptor
from google.protobuf.descriptor_pb2 import FileDescriptorProto, FileDescriptorSet

from recorder import topics

PROTO_CLASSES: dict[str, Any] = {
    topics.SCHEMA_JOINT_STATES: JointStates,
    topics.SCHEMA_COMPRESSED_IMAGE: CompressedImage,
    topics.SCHEMA_RAW_IMAGE: RawImage,
    topics.SCHEMA_CALIBRATION: CameraCalibration,
    topics.SCHEMA_TRANSFORMS: FrameTransforms,
    topics.SCHEMA_SCENE_UPDATE: SceneUpdate,
}

_VEC = {"type": "array", "items": {"type": "number"}}

ACTION_SCHEMA: dict[str, Any] = {
    "title": topics.SCHEMA_ACTION,
    "description": "Policy-rate action label: EE delta in the slave base frame + gripper.",
    "type": "object",
    "properties": {
        "translation": {**_VEC, "minItems": 3, "maxItems": 3, "description": "EE delta [m]"},
        "rotation": {
            **_VEC,
            "minItems": 3,
            "maxItems": 3,
            "description": "EE rotation delta, axis-angle [rad]",
        },
        "gripper": {"type": "number", "description": "gripper command, 0 open / 1 closed"},
    },
    "required": ["translation", "rotation", "gripper"],
}

SAFETY_FILTER_SCHEMA: dict[str, Any] = {
    "title": topics.SCHEMA_SAFETY_FILTER,
    "description": "One CBF-QP safety-filter step in a policy replay.",
    "type": "object",
    "properties": {
        "dq_nominal": {**_VEC, "description": "joint displacement asked by the policy [rad]"},
        "dq_safe": {**_VEC, "description": "joint displacement executed after the filter [rad]"},
        "intervened": {"type": "boolean", "description": "the filter changed the motion"},
        "intervention": {"type": "number", "description": "||dq_safe - dq_nominal||_2 [rad]"},
        "active_constraints": {
            "type": "array",
            "items": {"type": "string"},
            "description": "names of the constraints active at the solution",
        },
        "violation_steps": {
            "type": "integer",
            "description": "physics steps since the previous message with the robot more than "
            "1 mm inside an obstacle, measured by the simulator on its own collision geometry",
        },
        "penetration_m": {
            "type": "number",
            "description": "deepest penetration of the robot into an obstacle since the "
            "previous message [m] (simulator; <= 0: none)",
        },
        "touched": {
            "type": "array",
            "items": {"type": "string"},
            "description": "robot geom / obstacle pairs that were inside each other since the "
            "previous message",
        },
    },
    "required": ["dq_nominal", "dq_safe", "intervened", "intervention", "active_constraints"],
}

JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    topics.SCHEMA_ACTION: ACTION_SCHEMA,
    topics.SCHEMA_SAFETY_FILTER: SAFETY_FILTER_SCHEMA,
}


def _add_file(fd: FileDescriptor, out: FileDescriptorSet, seen: set[str]) -> None:
    if fd.name in seen:
        return
    seen.add(fd.name)
    for dep in fd.dependencies:
        _add_file(dep, out, seen)
    proto = FileDescriptorProto()
    fd.CopyToProto(proto)
    out.file.append(proto)


@cache
def schema_payload(name: str) -> tuple[str, bytes]:
    """(schema encoding, schema data) for a schema name of `topics.KNOWN_SCHEMAS`."""
    if name in PROTO_CLASSES:
        fds = FileDescriptorSet()
        _add_file(PROTO_CLASSES[name].DESCRIPTOR.file, fds, set())
        return "protobuf", fds.SerializeToString()
    if name in JSON_SCHEMAS:
        return "jsonschema", json.dumps(JSON_SCHEMAS[name]).encode()
    raise KeyError(f"Unknown schema {name!r}; known: {sorted(topics.KNOWN_SCHEMAS)}")
