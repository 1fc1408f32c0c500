"""Run the audit: read the columns the checks need from a log, refuse a log that is not intact (exit 2), build
the ``AuditContext`` and run every check of ``audit.checks.CHECKS`` in order. See ``audit.checks`` for what each
check applies to and judges.
"""

from __future__ import annotations

import struct
from pathlib import Path

import zstandard

from acrobot_hil.audit.checks import CHECKS, OPTIONAL
from acrobot_hil.audit.context import AuditContext, AuditInputError, AuditReport
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.recorder import topics
from acrobot_hil.recorder.columns import Columns, read_columns
from acrobot_hil.recorder.loginfo import LogError, LogInfo

__all__ = ["OBJECT_FIELDS", "WANTED", "AuditInputError", "AuditReport", "audit_columns", "audit_log"]

WANTED: dict[str, list[str]] = {
    topics.STATE: ["theta_p", "theta_a", "omega_p", "omega_a"],
    topics.COMMAND: ["tau_a"],
    topics.COM: ["theta_s"],
    topics.LOOP_TIMING: ["cycle", "deadline_miss"],
    topics.DRIVE_STATUS: ["statusword", "torque_actual", "emcy_code"],
    topics.SAFETY_EVENTS: ["kind", "reason", "cycle", "trip"],
    topics.CAN_FRAMES: ["arbitration_id", "is_extended", "dlc", "data"],
    topics.RECORDER_STATS: ["dropped"],
}
OBJECT_FIELDS = ("kind", "reason", "trip", "data")


def audit_columns(
    path: Path,
    cols: dict[str, Columns],
    info: LogInfo,
    limits_cfg: AcrobotConfig | None = None,
    limits_source: str | None = None,
) -> AuditReport:
    recorded: AcrobotConfig | None
    try:
        recorded = info.config()
    except LogError:
        if limits_cfg is None:
            raise
        recorded = None
    cfg = limits_cfg if limits_cfg is not None else recorded
    assert cfg is not None
    for need in (topics.STATE, topics.COMMAND):
        if need not in cols or len(cols[need]) == 0:
            present = ", ".join(sorted(t for t, i in info.topics.items() if i.count)) or "none"
            raise AuditInputError(f"{path}: required topic {need} is missing (topics with data: {present})")
    ctx = AuditContext(path, cols, info, cfg, recorded, limits_cfg, limits_source)
    report = AuditReport(path, limits_source or "recorded config")
    for check in CHECKS:
        if isinstance(check, OPTIONAL) and not check.applies(ctx):
            continue
        report.checks.append(check.run(ctx))
    return report


def audit_log(path: Path, limits_cfg: AcrobotConfig | None = None, limits_source: str | None = None) -> AuditReport:
    """Audit one log; LogError/AuditInputError (one line) when it is unreadable, not intact, or cannot be audited."""
    try:
        cols, info = read_columns(path, WANTED, object_fields=OBJECT_FIELDS)
    except LogError:
        raise
    except (OSError, ValueError, MemoryError, RecursionError, struct.error, zstandard.ZstdError) as err:
        # Reading is input handling: whatever the bytes do to a decoder, it is exit 2, never a "violation".
        raise LogError(f"{path}: unreadable log: {type(err).__name__}: {err}") from None
    if info.truncated:
        raise LogError(
            f"{path}: {info.describe_truncation()} (use `acrobot-hil log recover` to audit the readable part)"
        )
    if info.problems:
        raise LogError(f"{path}: the log is not intact: {info.describe_problems()}")
    return audit_columns(path, cols, info, limits_cfg, limits_source)
