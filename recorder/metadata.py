"""The `episode` metadata record: who recorded what, under which conditions, from which start.

Stored as the MCAP metadata record named `episode` (string -> string); `initial_objects`
(object poses and temperatures at start) is one JSON-encoded value.
"""

from __future__ import annotations

import datetime as dt
import json
from dataclasses import asdict, dataclass, field
from typing import Any

from recorder import topics
from recorder.errors import RecorderInputError

LIGHTINGS = ("normal", "dim")
THERMAL_GAINS = ("auto", "ambient")  # the thermal camera's gain (studio/sim/thermal.py, GAINS)


def _now_iso() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="milliseconds")


# The operator of an on-policy correction: a segment an operator (or the scripted expert) took
# over from a policy's rollout (studio/eval/correction.py); the trainer can weight them.
CORRECTION_OPERATOR = "correction"


@dataclass(frozen=True)
class EpisodeMeta:
    """Conditions of one episode. `variant`/`checkpoint` are set for policy replays only;
    `layout` is the scenario's layout variant (e.g. `opaque`, `two_boxes`, `mirror`).

    initial_objects: object name -> {"T_world_object": 4x4 nested list [m],
    "temperature_c": float, ...} as the scenario placed them at start.

    time_origin_ns: wall-clock time (Unix ns) of simulated t = 0. Every log time in the file
    is `time_origin_ns + simulated ns`, so viewers show the day it was recorded and episodes
    sort in time; the simulated time of a message is its log time minus this. `None` asks the
    Recorder to take the clock when the episode begins; files from before the field: 0.
    """

    scenario: str
    prompt: str
    seed: int = 0
    lighting: str = "normal"
    operator: str = "scripted"
    end_effector: str = "panda_hand"
    variant: str = ""
    checkpoint: str = ""
    software_version: str = ""
    start_time: str = field(default_factory=_now_iso)
    initial_objects: dict[str, Any] = field(default_factory=dict)
    layout: str = ""
    thermal_gain: str = "auto"  # episodes recorded before the field existed: "auto"
    time_origin_ns: int | None = None
    corrects: str = ""  # a correction episode: the rollout it corrects (checkpoint, seed, time)

    def __post_init__(self) -> None:
        if not self.scenario:
            raise RecorderInputError(
                f"EpisodeMeta.scenario must be a non-empty name, got {self.scenario!r}"
            )
        if self.lighting not in LIGHTINGS:
            raise RecorderInputError(
                f"EpisodeMeta.lighting {self.lighting!r}; accepted: {list(LIGHTINGS)}"
            )
        if self.thermal_gain not in THERMAL_GAINS:
            raise RecorderInputError(
                f"EpisodeMeta.thermal_gain {self.thermal_gain!r}; accepted: {list(THERMAL_GAINS)}"
            )
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise RecorderInputError(f"EpisodeMeta.seed must be an int, got {self.seed!r}")
        origin = self.time_origin_ns
        if origin is not None and (not isinstance(origin, int) or origin < 0):
            raise RecorderInputError(
                f"EpisodeMeta.time_origin_ns {origin!r}; accepted: None or Unix ns >= 0"
            )
        try:
            json.dumps(self.initial_objects)
        except TypeError as exc:
            raise RecorderInputError(
                f"EpisodeMeta.initial_objects must be JSON-serialisable (lists, not arrays): {exc}"
            ) from None

    def to_record(self) -> dict[str, str]:
        skip = {"initial_objects"} | ({"time_origin_ns"} if self.time_origin_ns is None else set())
        out = {k: str(v) for k, v in asdict(self).items() if k not in skip}
        out["initial_objects"] = json.dumps(self.initial_objects)
        out["format"] = topics.FORMAT_VERSION
        return out

    @classmethod
    def from_record(cls, rec: dict[str, str]) -> EpisodeMeta:
        try:
            seed = int(rec.get("seed", "0"))
        except ValueError:
            seed = 0
        try:
            origin = max(0, int(rec.get("time_origin_ns", "0")))
        except ValueError:
            origin = 0
        return cls(
            scenario=rec.get("scenario", "") or "unknown",
            prompt=rec.get("prompt", ""),
            seed=seed,
            lighting=rec.get("lighting", "normal")
            if rec.get("lighting") in LIGHTINGS
            else "normal",
            operator=rec.get("operator", ""),
            end_effector=rec.get("end_effector", ""),
            variant=rec.get("variant", ""),
            checkpoint=rec.get("checkpoint", ""),
            corrects=rec.get("corrects", ""),
            software_version=rec.get("software_version", ""),
            start_time=rec.get("start_time", ""),
            initial_objects=json.loads(rec.get("initial_objects", "{}") or "{}"),
            layout=rec.get("layout", ""),
            thermal_gain=rec.get("thermal_gain", "auto")
            if rec.get("thermal_gain") in THERMAL_GAINS
            else "auto",
            time_origin_ns=origin,
        )
