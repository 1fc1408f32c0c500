"""Safety events: what happened, why, in which cycle, and whether it stops the run."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal, get_args

# The one list of safety-event kinds. The recorder's schema (recorder/topics.py) and the audit
# (audit/checks.py) derive from EVENT_KINDS / EVENT_ROLES instead of keeping copies that drift.
EventKind = Literal[
    "torque_clamp",
    "velocity_limit",
    "angle_limit",
    "com_limit",
    "nan_guard",
    "tpdo_timeout",
    "tpdo_late",
    "heartbeat_lost",
    "drive_fault",
    "emcy",
    "deadline_miss",
    "encoder_glitch",
    "quick_stop",
    "signal",
    "exception",
    "torque_off",
    "end",
    "torque_tracking",
    "foreign_sdo",
]

EVENT_KINDS: tuple[EventKind, ...] = get_args(EventKind)

# What an event of each kind does in a normal run (in a dry run nothing trips):
#   "trip"        every event of the kind has trip=True and starts the controlled stop;
#   "conditional" trips only when the condition persists (encoder_glitch: a run of rejected samples);
#   "stop"        marks a stop started by something else (a trip, a signal, the end of the run);
#   "note"        recorded, the run goes on.
# The event's own ``trip`` field is authoritative; this table is for readers that only see kinds.
EventRole = Literal["trip", "conditional", "stop", "note"]
EVENT_ROLES: Mapping[EventKind, EventRole] = MappingProxyType(
    {
        "torque_clamp": "note",
        "velocity_limit": "trip",
        "angle_limit": "trip",
        "com_limit": "trip",
        "nan_guard": "trip",
        "tpdo_timeout": "trip",
        "tpdo_late": "note",
        "heartbeat_lost": "trip",
        "drive_fault": "trip",
        "emcy": "trip",
        "deadline_miss": "trip",  # emitted once, when the consecutive misses reach the limit
        "encoder_glitch": "conditional",
        "quick_stop": "stop",
        "signal": "stop",
        "exception": "stop",
        "torque_off": "stop",
        "end": "stop",
        "torque_tracking": "trip",
        "foreign_sdo": "conditional",  # trips on an object the boot configured
    }
)
# Kinds that can start the controlled stop themselves.
TRIP_KINDS: frozenset[EventKind] = frozenset(k for k, r in EVENT_ROLES.items() if r in ("trip", "conditional"))


@dataclass(frozen=True, slots=True)
class SafetyEvent:
    kind: EventKind
    reason: str
    cycle: int
    trip: bool = False  # True: this event starts the controlled stop

    def line(self) -> str:
        return f"{self.kind} at cycle {self.cycle}: {self.reason}"


@dataclass(slots=True)
class SafetyLog:
    """Events in order plus the first trip. The loop drains ``pending`` to the recorder after each cycle."""

    events: list[SafetyEvent] = field(default_factory=list)
    pending: list[SafetyEvent] = field(default_factory=list)
    trip: SafetyEvent | None = None

    def add(self, event: SafetyEvent) -> SafetyEvent:
        self.events.append(event)
        self.pending.append(event)
        if event.trip and self.trip is None:
            self.trip = event
        return event

    def drain(self) -> list[SafetyEvent]:
        out, self.pending = self.pending, []
        return out


def count_kinds(events: Iterable[SafetyEvent]) -> dict[str, int]:
    """How many events of each kind, in order of first appearance (the run summary's row)."""
    out: dict[str, int] = {}
    for e in events:
        out[e.kind] = out.get(e.kind, 0) + 1
    return out
