"""Topic names and their JSON schemas (the contract in ``team/contracts.md``).

Each schema is a JSON Schema (draft 2020-12) object in which every field has one
string ``type`` ("number", "integer", "string", "boolean", "array" or "object"):
no type unions, which Foxglove's JSON-Schema parser and databeam-mcap-reader
reject. A value that is not available, or a number that is not finite (JSON has
no NaN), is omitted from the message, never written as null, so such fields are
not ``required``. Every field's description names its SI unit, so Foxglove
Studio or any MCAP reader can decode and label a log from the file alone.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from typing import Any, Literal

STATE = "/acrobot/state"
COMMAND = "/acrobot/command"
COM = "/acrobot/com"
DISTURBANCE = "/acrobot/disturbance"
ESTIMATE = "/acrobot/estimate"
CAN_FRAMES = "/can/frames"
DRIVE_STATUS = "/drive/status"
LOOP_TIMING = "/loop/timing"
SAFETY_EVENTS = "/safety/events"
EMULATOR_TRUTH = "/emulator/truth"
RECORDER_STATS = "/recorder/stats"

JsonType = Literal["number", "integer", "string", "boolean", "array", "object"]
ESTIMATE_SOURCES = ("kalman", "mpc_observer")  # the values of /acrobot/estimate's ``source``


def _event_kinds() -> tuple[str, ...]:
    # The single source of the kinds. Imported when a schema is built, not with this module: the writer
    # process imports topics but must not load the safety package (it pulls in the config models); it
    # gets the schema bytes from its parent instead.
    from acrobot_hil.safety.events import EVENT_KINDS

    return tuple(EVENT_KINDS)


def __getattr__(name: str) -> Any:
    if name == "SAFETY_EVENT_KINDS":
        return _event_kinds()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True, slots=True)
class Field:
    """One message field: one JSON type, a description that carries the unit, and whether it is always there.

    ``required=False``: the key may be absent (the value was not available or not finite).
    ``choices``: the allowed strings (an ``enum``), resolved when the schema is built.
    """

    json_type: JsonType
    description: str
    required: bool = True
    choices: Callable[[], Sequence[str]] | None = None

    def schema(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": self.json_type, "description": self.description}
        if self.choices is not None:
            values = list(self.choices())
            out["enum"] = values
            out["description"] = f"{self.description} One of: {', '.join(values)}."
        return out


def _num(desc: str) -> Field:
    # Any number may be non-finite (a lost sensor, a diverged state): then its key is omitted.
    return Field("number", desc, required=False)


@dataclass(frozen=True, slots=True)
class TopicSpec:
    name: str
    schema_name: str
    title: str
    fields: dict[str, Field]

    def json_schema(self) -> dict[str, Any]:
        return {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": self.schema_name,
            "description": self.title + " A value that is not available or not finite is omitted.",
            "type": "object",
            "properties": {name: f.schema() for name, f in self.fields.items()},
            "required": [name for name, f in self.fields.items() if f.required],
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
            "T_s": _num("Controller's virtual CoM torque input T_s, absent unless the law is kapitza (N·m)."),
            "R_s": _num("Controller's virtual CoM radial input R_s, absent unless the law is kapitza (N)."),
        },
    ),
    TopicSpec(
        DISTURBANCE,
        "acrobot_hil.Disturbance",
        "External Cartesian force at the distal tip.",
        {"fx": _num("Horizontal tip force (N)."), "fy": _num("Vertical tip force, up positive (N).")},
    ),
    TopicSpec(
        ESTIMATE,
        "acrobot_hil.Estimate",
        "An estimate beside the measurement: the Kalman estimator's (estimator.kind: kalman) or the MPC's "
        "generalised-momentum observer's; one message per source and cycle.",
        {
            "source": Field(
                "string",
                "Which stage estimated it: 'kalman' (joint state and disturbances) or 'mpc_observer' "
                "(disturbances only).",
                choices=lambda: ESTIMATE_SOURCES,
            ),
            "theta_p": _num("Estimated passive joint angle from the upward vertical, CCW positive (rad)."),
            "theta_a": _num("Estimated active joint angle relative to the proximal link (rad)."),
            "omega_p": _num("Estimated passive joint rate (rad/s)."),
            "omega_a": _num("Estimated active joint rate (rad/s)."),
            "d_p": _num("Estimated generalised disturbance torque at the passive joint (N·m)."),
            "d_a": _num("Estimated generalised disturbance torque at the active joint (N·m)."),
        },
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
            "bus_time": _num(
                "When the frame passed the host's bus interface, one clock for both directions: the bus's "
                "receive timestamp for 'rx', the host's clock right after the send for 'tx' (UNIX time, s)."
            ),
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
            "emcy_code": Field("integer", "Last EMCY error code, absent if none (dimensionless).", required=False),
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
            "wire_bits": Field(
                "integer",
                "Bits on the wire of the frames the controller's transport passed this cycle (both directions), "
                "stuff bits and 3-bit interframe spaces included (bit).",
                required=False,
            ),
            "bus_load": _num(
                "Share of the cycle the bus was busy, wire_bits / (bus.bitrate × cycle period), 1 = full; "
                "absent without a bit rate (dimensionless)."
            ),
        },
    ),
    TopicSpec(
        SAFETY_EVENTS,
        "acrobot_hil.SafetyEvent",
        "A reaction or finding of the safety layer.",
        {
            "kind": Field("string", "Event kind.", choices=_event_kinds),
            "reason": Field("string", "Human-readable reason."),
            "cycle": Field("integer", "Control cycle at which it happened (count)."),
            "trip": Field(
                "boolean", "True if this event starts the controlled stop (torque off); may be absent.", required=False
            ),
        },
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

# (topic, schema name, schema bytes) of each declared channel, in ALL_TOPICS order.
ChannelTable = list[tuple[str, str, bytes]]


def declared(names: Collection[str] | None = None) -> tuple[str, ...]:
    """The topics a log declares: ``names`` (every topic if None) plus /recorder/stats, in ALL_TOPICS order.

    Raises ValueError for a name outside SPECS.
    """
    if names is None:
        return ALL_TOPICS
    unknown = sorted(set(names) - set(SPECS))
    if unknown:
        raise ValueError(f"unknown topic {unknown[0]!r}; known topics: {', '.join(ALL_TOPICS)}")
    wanted = {*names, RECORDER_STATS}
    return tuple(name for name in ALL_TOPICS if name in wanted)


def channel_table(names: Collection[str] | None = None) -> ChannelTable:
    """What a writer registers for ``declared(names)``: built once, in the control process."""
    return [(name, SPECS[name].schema_name, SPECS[name].schema_bytes()) for name in declared(names)]


__all__ = [
    "ALL_TOPICS",
    "CAN_FRAMES",
    "COM",
    "COMMAND",
    "DISTURBANCE",
    "DRIVE_STATUS",
    "EMULATOR_TRUTH",
    "ESTIMATE",
    "ESTIMATE_SOURCES",
    "LOOP_TIMING",
    "RECORDER_STATS",
    "SAFETY_EVENTS",
    "SPECS",
    "STATE",
    "ChannelTable",
    "Field",
    "JsonType",
    "TopicSpec",
    "channel_table",
    "declared",
]
