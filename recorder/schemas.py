"""Schema payloads for the MCAP Schema records: protobuf descriptor sets.

Foxglove and Rerun find a protobuf schema by its full name and a serialized
`google.protobuf.FileDescriptorSet` holding the message's .proto file and all its imports.
"""

from __future__ import annotations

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
from recorder.proto import Action, SafetyFilter

PROTO_CLASSES: dict[str, Any] = {
    topics.SCHEMA_JOINT_STATES: JointStates,
    topics.SCHEMA_COMPRESSED_IMAGE: CompressedImage,
    topics.SCHEMA_RAW_IMAGE: RawImage,
    topics.SCHEMA_CALIBRATION: CameraCalibration,
    topics.SCHEMA_TRANSFORMS: FrameTransforms,
    topics.SCHEMA_SCENE_UPDATE: SceneUpdate,
    topics.SCHEMA_ACTION: Action,  # the studio's own (recorder/proto.py)
    topics.SCHEMA_SAFETY_FILTER: SafetyFilter,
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
    raise KeyError(f"Unknown schema {name!r}; known: {sorted(topics.KNOWN_SCHEMAS)}")
