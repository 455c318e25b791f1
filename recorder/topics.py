"""Topic names, schema names, frame ids and joint names of a Safe-Night episode (the contract).

Every topic and field is documented in docs/recording.md; change both together.
"""

from __future__ import annotations

from typing import Final

# Topics (ARCHITECTURE.md, "Contracts").
MASTER_JOINT_STATES: Final = "/master/joint_states"  # 500 Hz
SLAVE_JOINT_COMMANDS: Final = "/slave/joint_commands"  # 1 kHz
SLAVE_JOINT_STATES: Final = "/slave/joint_states"  # 1 kHz
CAMERA_RGB: Final = "/camera/rgb"
CAMERA_THERMAL: Final = "/camera/thermal"
CAMERA_DEPTH: Final = "/camera/depth"
THERMAL_TEMPERATURE: Final = "/thermal/temperature"
DEPTH_METERS: Final = "/depth/meters"
ACTION: Final = "/action"
TF: Final = "/tf"
CALIBRATION_RGBD: Final = "/camera/rgbd_camera/calibration"
CALIBRATION_THERMAL: Final = "/camera/thermal_camera/calibration"
SAFETY_FILTER: Final = "/safety/filter"
ROBOT: Final = "/robot"  # the slave arm's meshes on its link frames (foxglove.SceneUpdate)

# Frame ids. RGB and depth come from one RGB-D camera; thermal from its own LWIR camera.
FRAME_WORLD: Final = "world"
FRAME_RGBD: Final = "rgbd_camera"
FRAME_THERMAL: Final = "thermal_camera"
FRAME_SLAVE_EE: Final = "slave_ee"

CALIBRATION_TOPIC_BY_FRAME: Final[dict[str, str]] = {
    FRAME_RGBD: CALIBRATION_RGBD,
    FRAME_THERMAL: CALIBRATION_THERMAL,
}

# Views as the policy sees them: name -> (topic, frame id).
VIEWS: Final[dict[str, tuple[str, str]]] = {
    "rgb": (CAMERA_RGB, FRAME_RGBD),
    "thermal": (CAMERA_THERMAL, FRAME_THERMAL),
    "depth": (CAMERA_DEPTH, FRAME_RGBD),
}

ARM_JOINTS: Final[tuple[str, ...]] = tuple(f"panda_joint{i}" for i in range(1, 8))
GRIPPER_JOINT: Final = "gripper"
JOINT_NAMES: Final[tuple[str, ...]] = (*ARM_JOINTS, GRIPPER_JOINT)
N_ARM: Final = len(ARM_JOINTS)
ACTION_DIM: Final = 7

# Schema names and encodings.
PROTOBUF: Final = "protobuf"
JSON: Final = "json"
SCHEMA_JOINT_STATES: Final = "foxglove.JointStates"
SCHEMA_COMPRESSED_IMAGE: Final = "foxglove.CompressedImage"
SCHEMA_RAW_IMAGE: Final = "foxglove.RawImage"
SCHEMA_CALIBRATION: Final = "foxglove.CameraCalibration"
SCHEMA_TRANSFORMS: Final = "foxglove.FrameTransforms"
SCHEMA_SCENE_UPDATE: Final = "foxglove.SceneUpdate"
SCHEMA_ACTION: Final = "safenight.Action"
SCHEMA_SAFETY_FILTER: Final = "safenight.SafetyFilter"

# topic -> (schema name, message encoding)
TOPIC_SCHEMAS: Final[dict[str, tuple[str, str]]] = {
    MASTER_JOINT_STATES: (SCHEMA_JOINT_STATES, PROTOBUF),
    SLAVE_JOINT_COMMANDS: (SCHEMA_JOINT_STATES, PROTOBUF),
    SLAVE_JOINT_STATES: (SCHEMA_JOINT_STATES, PROTOBUF),
    CAMERA_RGB: (SCHEMA_COMPRESSED_IMAGE, PROTOBUF),
    CAMERA_THERMAL: (SCHEMA_COMPRESSED_IMAGE, PROTOBUF),
    CAMERA_DEPTH: (SCHEMA_COMPRESSED_IMAGE, PROTOBUF),
    THERMAL_TEMPERATURE: (SCHEMA_RAW_IMAGE, PROTOBUF),
    DEPTH_METERS: (SCHEMA_RAW_IMAGE, PROTOBUF),
    ACTION: (SCHEMA_ACTION, PROTOBUF),
    TF: (SCHEMA_TRANSFORMS, PROTOBUF),
    CALIBRATION_RGBD: (SCHEMA_CALIBRATION, PROTOBUF),
    CALIBRATION_THERMAL: (SCHEMA_CALIBRATION, PROTOBUF),
    SAFETY_FILTER: (SCHEMA_SAFETY_FILTER, PROTOBUF),
    ROBOT: (SCHEMA_SCENE_UPDATE, PROTOBUF),
}
KNOWN_SCHEMAS: Final[frozenset[str]] = frozenset(s for s, _ in TOPIC_SCHEMAS.values())

# MCAP metadata record names.
META_EPISODE: Final = "episode"
META_RECOVERY: Final = "recovery"
META_STOPPED: Final = "stopped"
MCAP_PROFILE: Final = ""  # no ROS profile: Foxglove schemas and our own, all protobuf
FORMAT_VERSION: Final = "safenight-episode/1"
