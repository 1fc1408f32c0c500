"""Topic names and their JSON schemas (the contract in ``team/contracts.md``).

Each schema is a JSON Schema (draft 2020-12) object; every field's description
names its SI unit, so Foxglove Studio or any MCAP reader can decode and label a
log from the file alone. A ``null`` number means "not available" or "was not
finite" (JSON has no NaN; the recorder writes non-finite floats as null).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

STATE = "/acrobot/state"
COMMAND = "/acrobot/command"
COM = "/acrobot/com"
DISTURBANCE = "/acrobot/disturbance"
CAN_FRAMES = "/can/frames"
DRIVE_STATUS = "/drive/status"
LOOP_TIMING = "/loop/timing"
SAFETY_EVENTS = "/safety/events"
EMULATOR_TRUTH = "/emulator/truth"
RECORDER_STATS = "/recorder/stats"

SAFETY_EVENT_KINDS = (
    "torque_clamp",
    "velocity_limit",
    "angle_limit",
    "com_limit",
    "nan_guard",
    "tpdo_timeout",
    "heartbeat_lost",
    "drive_fault",
    "emcy",
    "quick_stop",
    "signal",
    "exception",
    "torque_off",
)


@dataclass(frozen=True, slots=True)
class Field:
    """One message field: JSON type(s) and a description that carries the unit."""

    json_type: str | tuple[str, ...]
    description: str

    def schema(self) -> dict[str, Any]:
        kind: Any = list(self.json_type) if isinstance(self.json_type, tuple) else self.json_type
        return {"type": kind, "description": self.description}


def _num(desc: str) -> Field:
    return Field(("number", "null"), desc)


@dataclass(frozen=True, slots=True)
class TopicSpec:
    name: str
    schema_name: str
    title: str
    fields: dict[str, Field]
    optional: frozenset[str] = frozenset()

    def json_schema(self) -> dict[str, Any]:
        return {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": self.schema_name,
            "description": self.title,
            "type": "object",
            "properties": {name: f.schema() for name, f in self.fields.items()},
            "required": [name for name in self.fields if name not in self.optional],
        }

    def schema_bytes(self) -> bytes:
        return json.dumps(self.json_schema(), separators=(",", ":")).encode()


_SPECS = (
    TopicSpec(
        STATE,
        "acrobot_hil.State",
        "Measured joint state as the controller saw it.",
        {
            "theta_p": _num("Passive (proximal) joint angle from the upward vertical, CCW positive (rad)."),
            "theta_a": _num("Active (distal) joint angle relative to the proximal link (rad)."),
            "omega_p": _num("Passive joint rate (rad/s)."),
            "omega_a": _num("Active joint rate (rad/s)."),
        },
    ),
    TopicSpec(
        COMMAND,
        "acrobot_hil.Command",
        "Active-joint torque command.",
        {
            "tau_a": _num("Torque actually commanded to the drive, after the safety layer (N·m)."),
            "tau_raw": _num("Controller output before the safety layer (N·m)."),
        },
    ),
    TopicSpec(
        COM,
        "acrobot_hil.Com",
        "Centre of mass as a variable-length single inverted pendulum (paper eqs 10-16).",
        {
            "theta_s": _num("CoM angle from the upward vertical, CCW positive (rad)."),
            "r_s": _num("Distance base to CoM (m)."),
            "omega_s": _num("CoM angular rate (rad/s)."),
            "r_dot": _num("CoM radial rate (m/s)."),
            "T_s": _num("Controller's virtual CoM torque input T_s, null if not the kapitza law (N·m)."),
            "R_s": _num("Controller's virtual CoM radial input R_s, null if not the kapitza law (N)."),
        },
    ),
    TopicSpec(
        DISTURBANCE,
        "acrobot_hil.Disturbance",
        "External Cartesian force at the distal tip.",
        {"fx": _num("Horizontal tip force (N)."), "fy": _num("Vertical tip force, up positive (N).")},
    ),
    TopicSpec(
        CAN_FRAMES,
        "acrobot_hil.CanFrame",
        "One CAN frame seen on the bus.",
        {
            "arbitration_id": Field("integer", "CAN identifier (dimensionless)."),
            "is_extended": Field("boolean", "29-bit identifier if true, else 11-bit."),
            "dlc": Field("integer", "Data length code (bytes)."),
            "data": Field("string", "Payload as a hex string (bytes)."),
            "direction": Field("string", "'rx' (received by the host) or 'tx' (sent by the host)."),
            "bus_time": _num("Bus timestamp of the frame (s)."),
        },
    ),
    TopicSpec(
        DRIVE_STATUS,
        "acrobot_hil.DriveStatus",
        "CiA-402 drive status.",
        {
            "statusword": Field("integer", "CiA-402 statusword 0x6041 (bit field, dimensionless)."),
            "state": Field("string", "Decoded CiA-402 state name."),
            "mode_display": Field("integer", "Modes of operation display 0x6061 (dimensionless)."),
            "torque_actual": _num("Measured joint torque (N·m)."),
            "emcy_code": Field(("integer", "null"), "Last EMCY error code, null if none (dimensionless)."),
        },
    ),
    TopicSpec(
        LOOP_TIMING,
        "acrobot_hil.LoopTiming",
        "Timing of one control cycle.",
        {
            "cycle": Field("integer", "Cycle number since start (count)."),
            "wakeup_jitter": _num("Wake-up time minus the absolute deadline (s)."),
            "sync_to_rpdo": _num("Time from SYNC to the received process data (s)."),
            "deadline_miss": Field("boolean", "True if the cycle missed its deadline."),
        },
    ),
    TopicSpec(
        SAFETY_EVENTS,
        "acrobot_hil.SafetyEvent",
        "A reaction or finding of the safety layer.",
        {
            "kind": Field("string", "Event kind: " + ", ".join(SAFETY_EVENT_KINDS) + "."),
            "reason": Field("string", "Human-readable reason."),
            "cycle": Field("integer", "Control cycle at which it happened (count)."),
            "trip": Field(("boolean", "null"), "Optional: true if this event starts the controlled stop (torque off)."),
        },
        optional=frozenset({"trip"}),
    ),
    TopicSpec(
        EMULATOR_TRUTH,
        "acrobot_hil.EmulatorTruth",
        "True plant state inside the emulator (not seen by the controller).",
        {
            "theta_p": _num("True passive joint angle (rad)."),
            "theta_a": _num("True active joint angle (rad)."),
            "omega_p": _num("True passive joint rate (rad/s)."),
            "omega_a": _num("True active joint rate (rad/s)."),
            "tau_applied": _num("Torque the emulated motor applied (N·m)."),
        },
    ),
    TopicSpec(
        RECORDER_STATS,
        "acrobot_hil.RecorderStats",
        "Recorder queue statistics, written by the recorder itself about once a second and at close.",
        {
            "queued": Field("integer", "Records accepted into the queue so far (count)."),
            "written": Field("integer", "Records written to the file so far (count)."),
            "dropped": Field("integer", "Records dropped because the queue was full (count)."),
            "encode_errors": Field("integer", "Records that could not be encoded as JSON (count)."),
        },
    ),
)

SPECS: dict[str, TopicSpec] = {spec.name: spec for spec in _SPECS}
ALL_TOPICS: tuple[str, ...] = tuple(SPECS)

__all__ = [
    "ALL_TOPICS",
    "CAN_FRAMES",
    "COM",
    "COMMAND",
    "DISTURBANCE",
    "DRIVE_STATUS",
    "EMULATOR_TRUTH",
    "LOOP_TIMING",
    "RECORDER_STATS",
    "SAFETY_EVENTS",
    "SAFETY_EVENT_KINDS",
    "SPECS",
    "STATE",
    "Field",
    "TopicSpec",
]
