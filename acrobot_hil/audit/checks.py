"""Safety audit of a recorded run.

Every check has a status: ``pass``, ``fail`` or ``n/a``. A check is "not
applicable" when the topics it needs were not logged (an offline-simulator log
has state, command, CoM and disturbance only); it is never silently passed.
Applicability rules:

* loop timing, TPDO timeouts and torque-off reactions need ``/loop/timing``
  (a log with loop timing comes from the real-time loop, whose safety-event
  stream is complete even when it is empty);
* drive faults and the measured torque need ``/drive/status``; EMCY frames need
  ``/drive/status`` or ``/can/frames``.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acrobot_hil.audit.emcy import Trip
from acrobot_hil.audit.emcy import findings as emcy_findings
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.dynamics import AcrobotModel
from acrobot_hil.recorder import topics
from acrobot_hil.recorder.columns import Columns, read_columns
from acrobot_hil.recorder.reader import LogError, LogInfo

# Safety events after which the torque must be off (torque_clamp, tpdo_late,
# deadline_miss are reactions/notes that keep running).
TRIP_KINDS = frozenset(
    {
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
    }
)
FAULT_BIT = 0x0008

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


class AuditInputError(Exception):
    """The audit cannot run (no limits, missing topics); ``str()`` is one line; exit code 2."""


@dataclass
class Check:
    name: str
    status: str  # "pass" | "fail" | "n/a"
    value: str
    limit: str
    detail: str = ""

    def to_json(self) -> dict[str, str]:
        return {
            "name": self.name,
            "status": self.status,
            "value": self.value,
            "limit": self.limit,
            "detail": self.detail,
        }


@dataclass
class AuditReport:
    log: Path
    limits_source: str
    checks: list[Check] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(c.status != "fail" for c in self.checks)

    @property
    def exit_code(self) -> int:
        return 0 if self.passed else 1

    def to_json(self) -> dict[str, Any]:
        return {
            "log": str(self.log),
            "limits_source": self.limits_source,
            "passed": self.passed,
            "counts": {s: sum(c.status == s for c in self.checks) for s in ("pass", "fail", "n/a")},
            "checks": [c.to_json() for c in self.checks],
        }

    def table(self) -> str:
        rows = [("check", "status", "value", "limit", "detail")]
        rows += [(c.name, c.status.upper(), c.value, c.limit, c.detail) for c in self.checks]
        widths = [max(len(r[i]) for r in rows) for i in range(4)]
        out = []
        for i, r in enumerate(rows):
            out.append("  ".join(r[j].ljust(widths[j]) for j in range(4)) + ("  " + r[4] if r[4] else ""))
            if i == 0:
                out.append("  ".join("-" * w for w in widths))
        verdict = "PASS" if self.passed else "FAIL"
        counts = self.to_json()["counts"]
        # Worded so CI log scanners never mistake it for a test runner's "N passed, N failed" line.
        out.append(
            f"audit {verdict} ({counts['pass']} checks pass, {counts['fail']} fail, {counts['n/a']} not applicable)"
        )
        return "\n".join(out)


def _fmt(x: float, unit: str = "") -> str:
    if not math.isfinite(x):
        return str(x)
    return f"{x:.6g}{(' ' + unit) if unit else ''}"


def _present(cols: dict[str, Columns], topic: str) -> bool:
    return topic in cols and len(cols[topic]) > 0


def _envelope(name: str, values: list[np.ndarray], limit: float, unit: str) -> Check:
    data = np.concatenate([np.asarray(v, dtype=float) for v in values]) if values else np.zeros(0)
    if data.size == 0:
        return Check(name, "n/a", "-", f"<= {_fmt(limit, unit)}", "no samples")
    finite = np.isfinite(data)
    peak = float(np.max(np.abs(data[finite]))) if np.any(finite) else math.nan
    bad = int(np.sum(np.abs(data[finite]) > limit))
    nonfinite = int(np.sum(~finite))
    ok = bad == 0 and nonfinite == 0
    detail = []
    if bad:
        detail.append(f"{bad} samples over the limit")
    if nonfinite:
        detail.append(f"{nonfinite} null/non-finite samples")
    return Check(
        name, "pass" if ok else "fail", f"max |x| = {_fmt(peak, unit)}", f"<= {_fmt(limit, unit)}", "; ".join(detail)
    )


def _compare_configs(recorded: AcrobotConfig, given: AcrobotConfig) -> list[str]:
    diffs = []
    for section in ("limits", "audit"):
        a = getattr(recorded, section).model_dump()
        b = getattr(given, section).model_dump()
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                diffs.append(f"{section}.{key}: log {a.get(key)!r} vs file {b.get(key)!r}")
    return diffs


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
    report = AuditReport(path, limits_source or "recorded config")
    checks = report.checks
    lim, aud = cfg.limits, cfg.audit

    if limits_cfg is not None:
        if recorded is None:
            checks.append(Check("config matches limits file", "fail", "no recorded config", limits_source or "", ""))
        else:
            diffs = _compare_configs(recorded, limits_cfg)
            checks.append(
                Check(
                    "config matches limits file",
                    "fail" if diffs else "pass",
                    f"{len(diffs)} differences",
                    "0 differences",
                    "; ".join(diffs[:6]) + (" …" if len(diffs) > 6 else ""),
                )
            )

    for need in (topics.STATE, topics.COMMAND):
        if not _present(cols, need):
            present = ", ".join(sorted(t for t, i in info.topics.items() if i.count)) or "none"
            raise AuditInputError(f"{path}: required topic {need} is missing (topics with data: {present})")

    # Log completeness: a record the recorder dropped may have held a violation.
    dropped = None
    if info.recorder is not None and "dropped" in info.recorder:
        dropped = int(info.recorder["dropped"])
    elif _present(cols, topics.RECORDER_STATS):
        dropped = int(np.nanmax(cols[topics.RECORDER_STATS]["dropped"]))
    if dropped is None:
        checks.append(Check("log complete (no dropped records)", "n/a", "-", "0", "no recorder statistics in the log"))
    else:
        checks.append(
            Check("log complete (no dropped records)", "pass" if dropped == 0 else "fail", str(dropped), "0", "")
        )

    st, cmd = cols[topics.STATE], cols[topics.COMMAND]
    checks.append(_envelope("commanded torque |tau_a|", [cmd["tau_a"]], lim.torque, "N·m"))
    drive = cols.get(topics.DRIVE_STATUS) if _present(cols, topics.DRIVE_STATUS) else None
    if drive is not None and np.any(np.isfinite(drive["torque_actual"])):
        checks.append(_envelope("measured torque |torque_actual|", [drive["torque_actual"]], lim.torque, "N·m"))
    else:
        checks.append(
            Check("measured torque |torque_actual|", "n/a", "-", f"<= {_fmt(lim.torque, 'N·m')}", "no /drive/status")
        )
    checks.append(
        _envelope("joint velocity |omega_p|,|omega_a|", [st["omega_p"], st["omega_a"]], lim.joint_velocity, "rad/s")
    )
    checks.append(_envelope("passive angle |theta_p|", [st["theta_p"]], lim.theta_p_max, "rad"))
    checks.append(_envelope("active angle |theta_a|", [st["theta_a"]], lim.theta_a_max, "rad"))
    if _present(cols, topics.COM):
        theta_s = cols[topics.COM]["theta_s"]
        src = ""
    else:
        m = AcrobotModel.from_params(cfg.plant)
        from acrobot_hil.analysis.forces import com_kinematics

        theta_s = com_kinematics(m, st["theta_p"], st["theta_a"], st["omega_p"], st["omega_a"])[4]
        src = "from /acrobot/state (no /acrobot/com)"
    com = _envelope("CoM angle |theta_s|", [theta_s], lim.com_angle_max, "rad")
    com.detail = "; ".join(x for x in (com.detail, src) if x)
    checks.append(com)

    timing = _present(cols, topics.LOOP_TIMING)
    events = cols.get(topics.SAFETY_EVENTS) if _present(cols, topics.SAFETY_EVENTS) else None
    kinds = [str(k) for k in events["kind"]] if events is not None else []

    if timing:
        lt = cols[topics.LOOP_TIMING]
        misses = int(np.nansum(lt["deadline_miss"]))
        cycles = len(lt)
        allowed = (
            aud.max_deadline_misses
            if aud.max_deadline_misses is not None
            else int(aud.max_deadline_miss_share * cycles)
        )
        checks.append(
            Check(
                "deadline misses",
                "pass" if misses <= allowed else "fail",
                f"{misses} of {cycles} cycles",
                f"<= {allowed}",
            )
        )
        tpdo = kinds.count("tpdo_timeout")
        checks.append(
            Check(
                "TPDO timeouts",
                "pass" if tpdo <= aud.max_tpdo_timeouts else "fail",
                str(tpdo),
                f"<= {aud.max_tpdo_timeouts}",
            )
        )
    else:
        checks.append(Check("deadline misses", "n/a", "-", "-", "no /loop/timing (not a real-time run)"))
        checks.append(Check("TPDO timeouts", "n/a", "-", f"<= {aud.max_tpdo_timeouts}", "no /loop/timing"))

    if drive is not None:
        sw = drive["statusword"]
        faults = int(np.sum((np.nan_to_num(sw, nan=0.0).astype(np.int64) & FAULT_BIT) != 0))
        fault_events = kinds.count("drive_fault")
        ok = faults == 0 and fault_events == 0
        checks.append(
            Check(
                "drive faults",
                "pass" if ok else "fail",
                f"{faults} fault statuswords, {fault_events} drive_fault events",
                "0",
            )
        )
    else:
        checks.append(Check("drive faults", "n/a", "-", "0", "no /drive/status"))

    can = cols.get(topics.CAN_FRAMES) if _present(cols, topics.CAN_FRAMES) else None
    if drive is not None or can is not None:
        checks.append(
            _emcy_check(can, drive, events, kinds.count("emcy"), aud.torque_off_within_cycles / cfg.bus.cycle_rate)
        )
    else:
        checks.append(Check("EMCY frames", "n/a", "-", "0 faults", "no /drive/status or /can/frames"))

    if timing:
        checks.append(_torque_off_check(cols, events, aud.torque_off_within_cycles, aud.torque_off_tolerance))
    else:
        checks.append(Check("torque off after safety events", "n/a", "-", "-", "no /loop/timing"))
    return report


def _is_trip(kind: object, flag: object) -> bool:
    """A logged ``trip`` flag decides; logs from before the flag existed fall back to the kind."""
    return flag is True or (flag is None and str(kind) in TRIP_KINDS)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _emcy_check(
    can: Columns | None, drive: Columns | None, events: Columns | None, emcy_events: int, window_s: float
) -> Check:
    trips = []
    if events is not None:
        trips = [
            Trip(float(t), str(k))
            for t, k, flag in zip(events.t, events["kind"], events["trip"], strict=True)
            if _is_trip(k, flag)
        ]
    found = emcy_findings(can, drive, trips, window_s)
    faults = found.faults
    value = ", ".join(
        (
            _plural(len(faults), "fault"),
            _plural(len(found.resets), "error reset") + " (informational)",
            _plural(emcy_events, "event"),
        )
    )
    detail = ""
    if faults:
        names = sorted({f.what() for f in faults})
        value += ": " + "; ".join(names[:3]) + (" …" if len(names) > 3 else "")
        untripped = f"{len(found.unhandled)} of {len(faults)} not followed by a tripping safety event"
        detail = f"{untripped}; first: {faults[0].describe()}"
    ok = not faults and emcy_events == 0
    return Check("EMCY frames", "pass" if ok else "fail", value, "0 faults", detail)


def _torque_off_check(cols: dict[str, Columns], events: Columns | None, within: int, tol: float) -> Check:
    limit = f"off within {within} cycles"
    if events is None:
        return Check("torque off after safety events", "pass", "no safety events", limit)
    trips = [
        (int(cycle), str(kind))
        for kind, cycle, flag in zip(events["kind"], events["cycle"], events["trip"], strict=True)
        if _is_trip(kind, flag)
    ]
    if not trips:
        return Check("torque off after safety events", "pass", f"{len(events)} events, none tripping", limit)
    lt = cols[topics.LOOP_TIMING]
    cycles, times = lt["cycle"], lt.t
    cmd = cols[topics.COMMAND]
    offs = cols[topics.SAFETY_EVENTS]
    off_cycles = sorted(int(c) for k, c in zip(offs["kind"], offs["cycle"], strict=True) if k == "torque_off")
    failures = []
    worst = 0
    for cycle, kind in trips:
        deadline_cycle = cycle + within
        # Time of the deadline cycle (the loop logs cycle numbers with times).
        j = int(np.searchsorted(cycles, deadline_cycle))
        t_deadline = float(times[-1]) + 1e-12 if j >= len(cycles) else float(times[j])
        after = cmd.t >= t_deadline - 1e-9
        if not np.any(after):
            after = cmd.t >= float(cmd.t[-1])  # the log ends first: the last command must be off
        off_event = next((c for c in off_cycles if c >= cycle), None)
        if not np.any(cmd.t >= float(times[min(int(np.searchsorted(cycles, cycle)), len(times) - 1)])):
            failures.append(f"{kind}@{cycle}: no command logged after it")
            continue
        on = np.abs(np.nan_to_num(cmd["tau_a"][after], nan=np.inf)) > tol
        if np.any(on):
            failures.append(f"{kind}@{cycle}: torque still on {int(on.sum())} samples after cycle {deadline_cycle}")
        if off_event is not None:
            worst = max(worst, off_event - cycle)
    value = f"{len(trips)} tripping events; latest torque_off {worst} cycles after"
    return Check(
        "torque off after safety events", "fail" if failures else "pass", value, limit, "; ".join(failures[:4])
    )


def audit_log(path: Path, limits_cfg: AcrobotConfig | None = None, limits_source: str | None = None) -> AuditReport:
    """Audit one log. LogError/AuditInputError (one line) when it cannot be read or audited."""
    cols, info = read_columns(path, WANTED, object_fields=OBJECT_FIELDS)
    if info.truncated:
        raise LogError(
            f"{path}: {info.describe_truncation()} (use `acrobot-hil log recover` to audit the readable part)"
        )
    return audit_columns(path, cols, info, limits_cfg, limits_source)
