"""Host-side safety layer: every path out of the loop ends with the torque off."""

from acrobot_hil.safety.envelope import Envelope, TorqueGuard
from acrobot_hil.safety.events import EventKind, SafetyEvent, SafetyLog
from acrobot_hil.safety.monitors import HeartbeatWatch, TpdoWatch

__all__ = [
    "Envelope",
    "EventKind",
    "HeartbeatWatch",
    "SafetyEvent",
    "SafetyLog",
    "TorqueGuard",
    "TpdoWatch",
]
