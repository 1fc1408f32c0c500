"""What the audit's checks share: the decoded log they see (``AuditContext``), the base class each check
derives from (``AuditCheck``: ``applies``/``evaluate``, n/a with a reason when it cannot apply), and what
they return (``Check``, gathered in an ``AuditReport``). The checks themselves are in ``audit.checks``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.recorder import topics
from acrobot_hil.recorder.columns import Columns
from acrobot_hil.recorder.loginfo import LogInfo
from acrobot_hil.safety.events import EventKind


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


def fmt_value(x: float, unit: str = "") -> str:
    """A measured value as the report shows it: six significant digits and its unit; inf and nan as such."""
    if not math.isfinite(x):
        return str(x)
    return f"{x:.6g}{(' ' + unit) if unit else ''}"
