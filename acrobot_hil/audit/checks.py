"""Safety audit of a recorded run: the registry of small checks (``CHECKS``), each a class (in
``audit.limit_checks`` and ``audit.event_checks``).

Every check in ``CHECKS`` has ``applies(ctx)`` and ``evaluate(ctx)``; ``ctx``
(``AuditContext``) is the decoded log: columns, metadata, the pacing (lockstep
or wall clock), the summary. A check that does not apply reports ``n/a`` with
the reason, and is never silently passed. Applicability:

* loop timing, TPDO timeouts, torque-off reactions and the proven end need
  ``/loop/timing`` (a log with loop timing comes from the real-time loop, whose
  safety-event stream is complete even when it is empty);
* deadline misses also need the run's pacing to be ``wall``: in lockstep the
  loop has no deadlines and never counts a miss, so a "0 misses" there would be
  a check that cannot fail;
* drive faults and the measured torque need ``/drive/status``; EMCY frames need
  ``/drive/status`` or ``/can/frames``;
* dropped records need the recorder's statistics (metadata or ``/recorder/stats``).

The proven end: a run log must show the stop with torque off, a ``torque_off``
(or ``end``) safety event at or after the last command with |tau_a| above the
tolerance, no such command after it, and, where ``/drive/status`` was logged,
a last drive sample that is not enabled with torque on. A recovered log of a
killed run (last torque on, drive enabled) fails it.

Limits come from the log's recorded config, or from ``--limits FILE``; with a
file, the recorded ``limits`` and ``audit`` sections must match it (that is a
check too) and the file's values are the ones applied.

Drive faults are read from statusword bit 3 (CiA-402 "Fault"), plus
``drive_fault`` safety events. The EMCY check fails on a fault signal: a CAN
frame with a standard COB-ID in 0x081–0x0FF and a non-zero error code, or whose
code cannot be read (not 8 bytes, or no ``data`` logged); a change of
``/drive/status`` ``emcy_code`` to a new non-zero code that no logged frame
explains; or an ``emcy`` safety event. Code 0x0000 ("error reset / no error",
sent when a fault has been cleared) is information and is only counted (see
``acrobot_hil.audit.emcy``).

Which event kinds trip and which mark a stop comes from the runtime's single
list, ``acrobot_hil.safety.events`` (``EVENT_KINDS``/``EVENT_ROLES``); a logged
``trip`` flag decides over the kind.

Exit codes: 0 every check passes (n/a allowed), 1 a violation, 2 the log is
unreadable or not intact. A log that is truncated, or whose integrity
cross-checks fail (counts against the summary statistics or the recorder's
``written`` count, CRCs, messages on undefined channels, the config attachment
against the config metadata), is invalid input: ``runner.audit_log`` raises
``LogError`` with one line, it is not audited.
"""

from __future__ import annotations

from acrobot_hil.audit.context import AuditCheck
from acrobot_hil.audit.event_checks import (
    TORQUE_OFF_KINDS,
    TRIP_KINDS,
    DriveFaults,
    EmcyFrames,
    ProvenEnd,
    TorqueOffAfterEvents,
)
from acrobot_hil.audit.limit_checks import (
    ComAngle,
    ConfigMatchesLimits,
    DeadlineMisses,
    Envelope,
    MeasuredTorque,
    NoDroppedRecords,
    TpdoTimeouts,
)
from acrobot_hil.recorder import topics

__all__ = ["CHECKS", "OPTIONAL", "TORQUE_OFF_KINDS", "TRIP_KINDS"]


CHECKS: tuple[AuditCheck, ...] = (
    ConfigMatchesLimits(),
    NoDroppedRecords(),
    Envelope("commanded torque |tau_a|", topics.COMMAND, ["tau_a"], "torque", "N·m"),
    MeasuredTorque(),
    Envelope("joint velocity |omega_p|,|omega_a|", topics.STATE, ["omega_p", "omega_a"], "joint_velocity", "rad/s"),
    Envelope("passive angle |theta_p|", topics.STATE, ["theta_p"], "theta_p_max", "rad"),
    Envelope("active angle |theta_a|", topics.STATE, ["theta_a"], "theta_a_max", "rad"),
    ComAngle(),
    DeadlineMisses(),
    TpdoTimeouts(),
    DriveFaults(),
    EmcyFrames(),
    TorqueOffAfterEvents(),
    ProvenEnd(),
)
# Shown only when a --limits file is given (the table kept its shape from before the registry).
OPTIONAL = (ConfigMatchesLimits,)
