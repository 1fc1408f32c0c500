"""The summary table ``acrobot-hil run`` prints at the end: bus, controller, loop timing, bus load, TPDOs,
torque, solver, safety events, real-time setup, recorder, live view and log, from a finished ``RunOutcome``."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.mpc_stats import MpcStats
from acrobot_hil.runtime.status import table
from acrobot_hil.safety.events import count_kinds

if TYPE_CHECKING:
    from acrobot_hil.runtime.service import RunOutcome

__all__ = ["format_summary", "summary_rows"]


def summary_rows(
    cfg: AcrobotConfig, outcome: RunOutcome, *, lockstep: bool, dry_run: bool, interface: str, channel: str
) -> list[tuple[str, str]]:
    """One (label, value) row per line of the summary; the recorder's row from ``outcome.recorder``."""
    rec = outcome.recorder
    rows: list[tuple[str, str]] = [
        (
            "bus",
            f"{interface} {channel} @ {cfg.bus.cycle_rate:g} Hz ({'lockstep' if lockstep else 'wall clock'})",
        ),
        ("controller", cfg.controller.kind + (" (dry run: zero torque)" if dry_run else "")),
    ]
    r = outcome.result
    if r is not None:
        s = r.stats.summary()

        def us(p: Any) -> str:
            return f"p50 {p.p50 * 1e6:.0f} µs, p99 {p.p99 * 1e6:.0f} µs, max {p.max * 1e6:.0f} µs"

        rows += [
            ("cycles", f"{r.cycles} ({r.run_cycles} balancing, {r.cycles - r.run_cycles} stopping)"),
            ("stop", r.stop_reason + (f" — {r.trip.reason}" if r.trip is not None else "")),
            ("wake-up jitter", us(s.jitter) if not lockstep else "n/a (lockstep)"),
            ("SYNC→RPDO", us(s.latency)),
            ("last TPDO→RPDO", us(s.host) if s.host is not None else "n/a"),
            ("bus load", _bus_load(s, cfg.bus.bitrate, cfg.bus.cycle_period)),
            ("deadline misses", f"{s.misses}" + (f" ({s.lost} lost slots)" if s.lost else "")),
            ("TPDOs missing", ", ".join(f"{k} {v}" for k, v in r.missing_tpdos.items())),
            ("TPDOs late", ", ".join(f"{k} {v}" for k, v in r.late_tpdos.items())),
            ("bad frames", str(r.bad_frames)),
            ("torque", f"peak {r.peak_torque:.1f} N·m, clamped {r.clamped_cycles} cycles"),
            *_solver_rows(outcome.controller_stats),
            ("final drive state", r.final_drive_state),
            ("safety events", ", ".join(f"{k} {v}" for k, v in sorted(count_kinds(r.events).items())) or "none"),
        ]
    if outcome.realtime is not None:
        realtime = outcome.realtime
        rows.append(("real-time", ", ".join(realtime.applied) or "off"))
        if realtime.unavailable:
            rows.append(("not permitted", "; ".join(realtime.unavailable)))
    rows.append(("recorder", f"queued {rec.queued}, written {rec.written}, dropped {rec.dropped}"))
    if outcome.live is not None:
        lv = outcome.live
        rows.append(
            (
                "live view",
                f"{outcome.live_url}: queued {lv.queued}, sent {lv.published}, "
                f"no subscriber {lv.unsubscribed}, dropped {lv.dropped}",
            )
        )
    if outcome.log_path is not None:
        rows.append(("log", str(outcome.log_path)))
    return rows


def _bus_load(s: Any, bitrate: int | None, period: float) -> str:
    """Bits on the wire per cycle ÷ (bitrate × period), from the frames the controller's transport passed."""
    load, bits = s.bus_load(bitrate, period), s.wire_bits
    if bits is None:
        return "n/a"
    per = f"{bits.p50:.0f} / {bits.p99:.0f} / {bits.max:.0f} bits per cycle (p50 / p99 / max)"
    if load is None:
        return f"n/a (no bit rate); {per}"
    return f"p50 {load.p50:.1%}, p99 {load.p99:.1%}, max {load.max:.1%} of {bitrate:g} bit/s; {per}"


def _solver_rows(stats: Any) -> list[tuple[str, str]]:
    if not isinstance(stats, MpcStats):
        return []
    times = sorted(stats.solve_times)
    median = f", median {times[len(times) // 2] * 1e3:.1f} ms, max {stats.solve_time_max * 1e3:.1f} ms" if times else ""
    where = "background" if stats.background else "inline"
    return [("mpc solves", f"{stats.solves} ({where}), {stats.failed} failed, {stats.skipped} skipped{median}")]


def format_summary(rows: list[tuple[str, str]]) -> str:
    return table(rows)
