"""The audit's event checks: drive faults, EMCY frames, torque off after every tripping safety event, and the
proven end of a run. Registered in ``audit.checks.CHECKS``; what each applies to is in that module's
description. Which kinds trip and which show the torque going off comes from the runtime's one list."""

from __future__ import annotations

import math

import numpy as np

from acrobot_hil.audit.context import AuditCheck, AuditContext, Check, fmt_value
from acrobot_hil.audit.emcy import Trip
from acrobot_hil.audit.emcy import findings as emcy_findings
from acrobot_hil.cia import State, decode_statusword
from acrobot_hil.recorder import topics
from acrobot_hil.recorder.columns import Columns
from acrobot_hil.safety.events import EVENT_KINDS, EVENT_ROLES, EventKind

# From the runtime's one list: kinds that trip whenever they are logged (a log without the `trip`
# flag falls back to these; "conditional" kinds trip only when their flag says so).
TRIP_KINDS = frozenset(k for k in EVENT_KINDS if EVENT_ROLES[k] == "trip")
# Kinds that show the torque going off as part of the stop (not merely a stop being asked for).
# Typed as EventKind, so a renamed or removed kind is a mypy error here, not a check that silently
# finds nothing (tests/audit/test_event_kinds.py checks the same at run time).
TORQUE_OFF_KINDS: frozenset[EventKind] = frozenset(("torque_off", "end"))
FAULT_BIT = 0x0008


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
            failures.append(
                f"no torque_off event: the log ends without a visible stop (last tau_a = {fmt_value(last_tau)})"
            )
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
                failures.append(f"drive still enabled at the end (torque_actual {fmt_value(float(ta), 'N·m')})")
        when = fmt_value(last_on, "s") if math.isfinite(last_on) else "never"
        value = f"{offs.size} torque_off events; last |tau_a| > tol at {when}"
        return Check(self.name, "fail" if failures else "pass", value, self.limit, "; ".join(failures))


def _drive_state(statusword: float) -> State | None:
    if not math.isfinite(statusword):
        return None
    try:
        return decode_statusword(int(statusword))
    except ValueError:
        return None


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
