"""Safety audit of a recorded run: one registry of small checks.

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
against the config metadata), is invalid input: ``audit_log`` raises
``LogError`` with one line, it is not audited.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zstandard

from acrobot_hil.audit.emcy import Trip
from acrobot_hil.audit.emcy import findings as emcy_findings
from acrobot_hil.cia import State, decode_statusword
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.dynamics import AcrobotModel, com_state
from acrobot_hil.recorder import topics
from acrobot_hil.recorder.columns import Columns, read_columns
from acrobot_hil.recorder.reader import LogError, LogInfo
from acrobot_hil.safety.envelope import from_equilibrium
from acrobot_hil.safety.events import EVENT_KINDS, EVENT_ROLES, EventKind

# From the runtime's one list: kinds that trip whenever they are logged (a log without the `trip`
# flag falls back to these; "conditional" kinds trip only when their flag says so).
TRIP_KINDS = frozenset(k for k in EVENT_KINDS if EVENT_ROLES[k] == "trip")
# Kinds that show the torque going off as part of the stop (not merely a stop being asked for).
# Typed as EventKind, so a renamed or removed kind is a mypy error here, not a check that silently
# finds nothing (tests/audit/test_event_kinds.py checks the same at run time).
TORQUE_OFF_KINDS: frozenset[EventKind] = frozenset(("torque_off", "end"))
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


# --- the decoded log -------------------------------------------------------------------------------


@dataclass
class AuditContext:
    """What every check sees: the columns, the log's metadata and summary, the limits applied."""

    path: Path
    cols: dict[str, Columns]
    info: LogInfo
    cfg: AcrobotConfig  # the limits applied (the file's with --limits, else the recorded ones)
    recorded: AcrobotConfig | None
    limits_cfg: AcrobotConfig | None
    limits_source: str | None

    def has(self, topic: str) -> bool:
        return topic in self.cols and len(self.cols[topic]) > 0

    @property
    def pacing(self) -> str | None:
        """ "lockstep" or "wall" from the run metadata; None when the log does not say."""
        value = self.info.run_raw.get("pacing")
        return value if value in ("lockstep", "wall") else None

    @property
    def run_log(self) -> bool:
        """A log of the real-time loop (it writes /loop/timing every cycle)."""
        return self.has(topics.LOOP_TIMING)

    @property
    def events(self) -> Columns | None:
        return self.cols[topics.SAFETY_EVENTS] if self.has(topics.SAFETY_EVENTS) else None

    @property
    def kinds(self) -> list[str]:
        ev = self.events
        return [str(k) for k in ev["kind"]] if ev is not None else []

    def count(self, kind: EventKind) -> int:
        """Logged events of ``kind``; typed, so a kind the runtime's list lacks is a mypy error."""
        return self.kinds.count(kind)

    @property
    def drive(self) -> Columns | None:
        return self.cols[topics.DRIVE_STATUS] if self.has(topics.DRIVE_STATUS) else None


class AuditCheck:
    """One check: ``applies`` decides whether it can say anything about this log, ``evaluate`` judges."""

    name = ""
    limit = "-"

    def applies(self, ctx: AuditContext) -> bool:
        return True

    def na_reason(self, ctx: AuditContext) -> str:
        return ""

    def limit_text(self, ctx: AuditContext) -> str:
        return self.limit

    def evaluate(self, ctx: AuditContext) -> Check:
        raise NotImplementedError

    def run(self, ctx: AuditContext) -> Check:
        if not self.applies(ctx):
            return Check(self.name, "n/a", "-", self.limit_text(ctx), self.na_reason(ctx))
        return self.evaluate(ctx)


def _fmt(x: float, unit: str = "") -> str:
    if not math.isfinite(x):
        return str(x)
    return f"{x:.6g}{(' ' + unit) if unit else ''}"


def _envelope(name: str, values: Sequence[np.ndarray], limit: float, unit: str) -> Check:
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
        detail.append(f"{nonfinite} absent/non-finite samples")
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


# --- the checks ------------------------------------------------------------------------------------


class ConfigMatchesLimits(AuditCheck):
    name = "config matches limits file"

    def applies(self, ctx: AuditContext) -> bool:
        return ctx.limits_cfg is not None

    def na_reason(self, ctx: AuditContext) -> str:
        return "no --limits file"

    def evaluate(self, ctx: AuditContext) -> Check:
        assert ctx.limits_cfg is not None
        if ctx.recorded is None:
            return Check(self.name, "fail", "no recorded config", ctx.limits_source or "", "")
        diffs = _compare_configs(ctx.recorded, ctx.limits_cfg)
        return Check(
            self.name,
            "fail" if diffs else "pass",
            f"{len(diffs)} differences",
            "0 differences",
            "; ".join(diffs[:6]) + (" …" if len(diffs) > 6 else ""),
        )


class NoDroppedRecords(AuditCheck):
    """A record the recorder dropped may have held a violation."""

    name = "log complete (no dropped records)"
    limit = "0"

    def applies(self, ctx: AuditContext) -> bool:
        return (ctx.info.recorder is not None and "dropped" in ctx.info.recorder) or ctx.has(topics.RECORDER_STATS)

    def na_reason(self, ctx: AuditContext) -> str:
        return "no recorder statistics in the log"

    def evaluate(self, ctx: AuditContext) -> Check:
        rec = ctx.info.recorder
        if rec is not None and "dropped" in rec:
            try:
                dropped = int(rec["dropped"])
            except ValueError:
                return Check(self.name, "fail", repr(rec["dropped"]), "0", "recorder metadata 'dropped' is not a count")
            source = "recorder metadata"
        else:
            col = ctx.cols[topics.RECORDER_STATS]["dropped"]
            if not np.all(np.isfinite(col)):
                return Check(self.name, "fail", "unknown", "0", "a /recorder/stats message lacks 'dropped'")
            dropped = int(np.max(col))
            source = "last /recorder/stats"
        return Check(self.name, "pass" if dropped == 0 else "fail", str(dropped), "0", source if dropped else "")


class Envelope(AuditCheck):
    def __init__(self, name: str, topic: str, fields: Sequence[str], limit_name: str, unit: str) -> None:
        self.name, self.topic, self.fields, self.limit_name, self.unit = name, topic, fields, limit_name, unit

    def _limit(self, ctx: AuditContext) -> float:
        return float(getattr(ctx.cfg.limits, self.limit_name))

    def limit_text(self, ctx: AuditContext) -> str:
        return f"<= {_fmt(self._limit(ctx), self.unit)}"

    def applies(self, ctx: AuditContext) -> bool:
        return ctx.has(self.topic)

    def na_reason(self, ctx: AuditContext) -> str:
        return f"no {self.topic}"

    def evaluate(self, ctx: AuditContext) -> Check:
        cols = ctx.cols[self.topic]
        values = [cols[f] for f in self.fields]
        if self.limit_name == "theta_p_max":  # measured from the run's equilibrium, as the loop's envelope does
            values = [from_equilibrium(np.asarray(v, dtype=float), ctx.cfg.limits.posture) for v in values]
        return _envelope(self.name, values, self._limit(ctx), self.unit)


class MeasuredTorque(Envelope):
    def __init__(self) -> None:
        super().__init__("measured torque |torque_actual|", topics.DRIVE_STATUS, ["torque_actual"], "torque", "N·m")

    def applies(self, ctx: AuditContext) -> bool:
        drive = ctx.drive
        return drive is not None and bool(np.any(np.isfinite(drive["torque_actual"])))

    def na_reason(self, ctx: AuditContext) -> str:
        return "no /drive/status" if ctx.drive is None else "/drive/status holds no torque_actual"


class ComAngle(AuditCheck):
    name = "CoM angle |theta_s|"

    def limit_text(self, ctx: AuditContext) -> str:
        return f"<= {_fmt(ctx.cfg.limits.com_angle_max, 'rad')}"

    def evaluate(self, ctx: AuditContext) -> Check:
        if ctx.has(topics.COM):
            theta_s = ctx.cols[topics.COM]["theta_s"]
            src = ""
        else:
            # The CoM kinematics come from dynamics (down the data path), not from the analysis package.
            st = ctx.cols[topics.STATE]
            m = AcrobotModel.from_params(ctx.cfg.plant)
            theta_s = com_state(m, st["theta_p"], st["theta_a"], st["omega_p"], st["omega_a"], xp=np).theta_s
            src = "from /acrobot/state (no /acrobot/com)"
        theta_s = from_equilibrium(np.asarray(theta_s, dtype=float), ctx.cfg.limits.posture)
        com = _envelope(self.name, [theta_s], ctx.cfg.limits.com_angle_max, "rad")
        com.detail = "; ".join(x for x in (com.detail, src) if x)
        return com


class DeadlineMisses(AuditCheck):
    name = "deadline misses"

    def applies(self, ctx: AuditContext) -> bool:
        return ctx.run_log and ctx.pacing == "wall"

    def na_reason(self, ctx: AuditContext) -> str:
        if not ctx.run_log:
            return "no /loop/timing (not a real-time run)"
        if ctx.pacing == "lockstep":
            return "lockstep pacing: no deadlines, misses are never counted"
        return "the run metadata does not say the pacing (lockstep or wall)"

    def evaluate(self, ctx: AuditContext) -> Check:
        lt = ctx.cols[topics.LOOP_TIMING]
        flags = lt["deadline_miss"]
        cycles = len(lt)
        aud = ctx.cfg.audit
        allowed = (
            aud.max_deadline_misses
            if aud.max_deadline_misses is not None
            else int(aud.max_deadline_miss_share * cycles)
        )
        unknown = int(np.sum(~np.isfinite(flags)))
        misses = int(np.nansum(flags))
        ok = misses <= allowed and unknown == 0
        detail = f"{unknown} cycles without a deadline_miss flag" if unknown else ""
        return Check(self.name, "pass" if ok else "fail", f"{misses} of {cycles} cycles", f"<= {allowed}", detail)


class TpdoTimeouts(AuditCheck):
    name = "TPDO timeouts"

    def limit_text(self, ctx: AuditContext) -> str:
        return f"<= {ctx.cfg.audit.max_tpdo_timeouts}"

    def applies(self, ctx: AuditContext) -> bool:
        return ctx.run_log

    def na_reason(self, ctx: AuditContext) -> str:
        return "no /loop/timing"

    def evaluate(self, ctx: AuditContext) -> Check:
        tpdo = ctx.count("tpdo_timeout")
        allowed = ctx.cfg.audit.max_tpdo_timeouts
        return Check(self.name, "pass" if tpdo <= allowed else "fail", str(tpdo), f"<= {allowed}")


class DriveFaults(AuditCheck):
    name = "drive faults"
    limit = "0"

    def applies(self, ctx: AuditContext) -> bool:
        return ctx.drive is not None

    def na_reason(self, ctx: AuditContext) -> str:
        return "no /drive/status"

    def evaluate(self, ctx: AuditContext) -> Check:
        assert ctx.drive is not None
        sw = ctx.drive["statusword"]
        faults = int(np.sum((np.nan_to_num(sw, nan=0.0).astype(np.int64) & FAULT_BIT) != 0))
        fault_events = ctx.count("drive_fault")
        ok = faults == 0 and fault_events == 0
        value = f"{faults} fault statuswords, {fault_events} drive_fault events"
        return Check(self.name, "pass" if ok else "fail", value, "0")


class EmcyFrames(AuditCheck):
    name = "EMCY frames"
    limit = "0 faults"

    def applies(self, ctx: AuditContext) -> bool:
        return ctx.drive is not None or ctx.has(topics.CAN_FRAMES)

    def na_reason(self, ctx: AuditContext) -> str:
        return "no /drive/status or /can/frames"

    def evaluate(self, ctx: AuditContext) -> Check:
        can = ctx.cols[topics.CAN_FRAMES] if ctx.has(topics.CAN_FRAMES) else None
        window_s = ctx.cfg.audit.torque_off_within_cycles / ctx.cfg.bus.cycle_rate
        return _emcy_check(can, ctx.drive, ctx.events, ctx.count("emcy"), window_s)


class TorqueOffAfterEvents(AuditCheck):
    name = "torque off after safety events"

    def limit_text(self, ctx: AuditContext) -> str:
        return f"off within {ctx.cfg.audit.torque_off_within_cycles} cycles"

    def applies(self, ctx: AuditContext) -> bool:
        return ctx.run_log

    def na_reason(self, ctx: AuditContext) -> str:
        return "no /loop/timing"

    def evaluate(self, ctx: AuditContext) -> Check:
        aud = ctx.cfg.audit
        return _torque_off_check(ctx.cols, ctx.events, aud.torque_off_within_cycles, aud.torque_off_tolerance)


class ProvenEnd(AuditCheck):
    """The run's end must be visible: the stop with torque off after the last torque command."""

    name = "proven end (stop with torque off)"
    limit = "torque_off after the last torque"

    def applies(self, ctx: AuditContext) -> bool:
        return ctx.run_log

    def na_reason(self, ctx: AuditContext) -> str:
        return "no /loop/timing (not a real-time run: no stop sequence)"

    def evaluate(self, ctx: AuditContext) -> Check:
        tol = ctx.cfg.audit.torque_off_tolerance
        cmd = ctx.cols[topics.COMMAND]
        tau = np.abs(np.nan_to_num(np.asarray(cmd["tau_a"], dtype=float), nan=np.inf))
        on = tau > tol
        last_on = float(cmd.t[on][-1]) if np.any(on) else -math.inf
        last_tau = float(cmd["tau_a"][-1])
        ev = ctx.events
        offs = (
            np.array([float(t) for t, k in zip(ev.t, ev["kind"], strict=True) if str(k) in TORQUE_OFF_KINDS])
            if ev is not None
            else np.zeros(0)
        )
        failures: list[str] = []
        if offs.size == 0:
            failures.append(f"no torque_off event: the log ends without a visible stop (last tau_a = {_fmt(last_tau)})")
        elif float(offs.max()) < last_on:
            failures.append(
                f"torque on ({int(np.sum(cmd.t[on] > offs.max()))} commands) after the last torque_off at"
                f" {offs.max():.3f} s; last at {last_on:.3f} s"
            )
        drive = ctx.drive
        if drive is not None:
            sw, ta = drive["statusword"][-1], drive["torque_actual"][-1]
            state = _drive_state(sw)
            if state is State.OPERATION_ENABLED and not (math.isfinite(ta) and abs(ta) <= tol):
                failures.append(f"drive still enabled at the end (torque_actual {_fmt(float(ta), 'N·m')})")
        when = _fmt(last_on, "s") if math.isfinite(last_on) else "never"
        value = f"{offs.size} torque_off events; last |tau_a| > tol at {when}"
        return Check(self.name, "fail" if failures else "pass", value, self.limit, "; ".join(failures))


def _drive_state(statusword: float) -> State | None:
    if not math.isfinite(statusword):
        return None
    try:
        return decode_statusword(int(statusword))
    except ValueError:
        return None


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
_OPTIONAL = (ConfigMatchesLimits,)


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
        if isinstance(check, _OPTIONAL) and not check.applies(ctx):
            continue
        report.checks.append(check.run(ctx))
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
