"""Safety events: what happened, why, in which cycle, and whether it stops the run."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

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
]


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

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for e in self.events:
            out[e.kind] = out.get(e.kind, 0) + 1
        return out
