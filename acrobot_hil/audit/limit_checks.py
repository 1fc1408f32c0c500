"""The audit's limit checks: the recorded config against ``--limits``, no dropped records, the envelopes
(commanded and measured torque, joint velocity, θ_p, θ_a, the CoM angle), deadline misses and TPDO timeouts.
Registered in ``audit.checks.CHECKS``; what each applies to is in that module's description."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from acrobot_hil.audit.context import AuditCheck, AuditContext, Check, fmt_value
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.dynamics import AcrobotModel, com_state
from acrobot_hil.recorder import topics
from acrobot_hil.safety.envelope import from_equilibrium


def _envelope(name: str, values: Sequence[np.ndarray], limit: float, unit: str) -> Check:
    data = np.concatenate([np.asarray(v, dtype=float) for v in values]) if values else np.zeros(0)
    if data.size == 0:
        return Check(name, "n/a", "-", f"<= {fmt_value(limit, unit)}", "no samples")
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
        name,
        "pass" if ok else "fail",
        f"max |x| = {fmt_value(peak, unit)}",
        f"<= {fmt_value(limit, unit)}",
        "; ".join(detail),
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
        return f"<= {fmt_value(self._limit(ctx), self.unit)}"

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
        return f"<= {fmt_value(ctx.cfg.limits.com_angle_max, 'rad')}"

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
