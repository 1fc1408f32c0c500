"""Host-side safety layer: every path out of the loop ends with the torque off."""

from acrobot_hil.safety.envelope import Envelope, TorqueGuard
from acrobot_hil.safety.events import EVENT_KINDS, EVENT_ROLES, TRIP_KINDS, EventKind, EventRole, SafetyEvent, SafetyLog
from acrobot_hil.safety.monitors import HeartbeatWatch, SdoGuard, TorqueTracking, TpdoWatch

__all__ = [
    "EVENT_KINDS",
    "EVENT_ROLES",
    "TRIP_KINDS",
    "Envelope",
    "EventKind",
    "EventRole",
    "HeartbeatWatch",
    "SafetyEvent",
    "SafetyLog",
    "SdoGuard",
    "TorqueGuard",
    "TorqueTracking",
    "TpdoWatch",
]
