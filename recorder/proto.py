"""The studio's own protobuf messages, `safenight.Action` (`/action`) and
`safenight.SafetyFilter` (`/safety/filter`), built here from a descriptor (no protoc, no
generated file) in a pool of their own.

Protobuf rather than JSON so that viewers decode them by reflection from the file's own
schema, as they do the Foxglove messages: Rerun's MCAP loader turns protobuf into structured
columns and leaves JSON as raw bytes; Foxglove plots either. Files from before (JSON) still
read: `recorder.codec` tells the two apart by the first byte.
"""

from __future__ import annotations

from typing import Any

from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FieldDescriptorProto, FileDescriptorProto

_F = FieldDescriptorProto
DOUBLE, BOOL, INT64, STRING = _F.TYPE_DOUBLE, _F.TYPE_BOOL, _F.TYPE_INT64, _F.TYPE_STRING
ONE, MANY = _F.LABEL_OPTIONAL, _F.LABEL_REPEATED

MESSAGES: dict[str, tuple[tuple[str, int, int], ...]] = {
    # EE delta in the slave base frame [m], its rotation (axis-angle) [rad], gripper 0 / 1
    "Action": (("translation", DOUBLE, MANY), ("rotation", DOUBLE, MANY), ("gripper", DOUBLE, ONE)),
    # one CBF-QP step: joint displacements asked and executed [rad], whether and how much the
    # filter changed them, the active constraints, and the simulator's own collision check
    # since the previous message (steps more than 1 mm inside, deepest penetration [m], pairs)
    "SafetyFilter": (
        ("dq_nominal", DOUBLE, MANY),
        ("dq_safe", DOUBLE, MANY),
        ("intervened", BOOL, ONE),
        ("intervention", DOUBLE, ONE),
        ("active_constraints", STRING, MANY),
        ("violation_steps", INT64, ONE),
        ("penetration_m", DOUBLE, ONE),
        ("touched", STRING, MANY),
    ),
}


def _file() -> FileDescriptorProto:
    f = FileDescriptorProto(name="safenight/messages.proto", package="safenight", syntax="proto3")
    for name, fields in MESSAGES.items():
        m = f.message_type.add(name=name)
        for number, (field, kind, label) in enumerate(fields, start=1):
            m.field.add(name=field, number=number, type=kind, label=label)
    return f


FILE = _file()
_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(FILE)
Action: Any = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("safenight.Action"))
SafetyFilter: Any = message_factory.GetMessageClass(
    _POOL.FindMessageTypeByName("safenight.SafetyFilter")
)
