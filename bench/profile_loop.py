"""Where the host's share of a cycle goes: last TPDO in → RPDO out, phase by phase.

    .venv/bin/python bench/profile_loop.py                       # lockstep, built-in emulator, 5 s, logging on
    .venv/bin/python bench/profile_loop.py --pacing wall --duration 10
    .venv/bin/python bench/profile_loop.py --cprofile out.prof   # plus cProfile of the whole loop
    .venv/bin/python bench/profile_loop.py --emulator process    # bench_loop's set-up: emulator in its own process

``--emulator process`` is the benchmark's "ours" (``bench_loop.bench_config``, wall clock, the emulator in a
child process on the loopback socket): no emulator thread shares the loop's GIL, as in the in-process lockstep
run, where the emulator's work after its TPDOs (the plant's truth, logged) competes with the host share.

The real service (``run_service``, the paper config, the MCAP recorder on, the realistic twin as
``configs/paper.yaml`` sets it up) runs with each phase of the loop's path between the last TPDO and the
RPDO wrapped in a ``perf_counter_ns`` pair. The wrappers cost time themselves (``probe_overhead_ns``, measured
on an empty wrapped call, is reported and NOT subtracted). Phases, in the order they run:

* ``tail``: the rest of the TPDO wait after the last TPDO was routed (the loop's all-fresh test);
* ``tpdo_end``, ``heartbeat``: the comm monitors' per-cycle close (TpdoWatch.end_cycle, HeartbeatWatch.check;
  both after the RPDO, ``end_cycle`` before it only in a cycle that lacked a TPDO);
* ``decode``: counts → SI, plausibility, the statusword;
* ``policy``: the whole ``CyclePolicy.step``, and inside it ``tracking``, ``envelope``, ``controller``, ``clamp``;
* ``encode``: the RPDO frame; ``send``: the bus send of it (``Transport._send``: the loop stamps the RPDO's
  time there and runs the taps after it);
* after the RPDO: ``taps`` (the RPDO's transport taps: wire meter, raw-frame record) and ``predict`` (the
  law's deferred work, ``after_command``: the Kalman stage's prediction for the next cycle).

``host`` is the loop's own figure (``CycleStats``: last TPDO in → RPDO out). Percentiles over cycles
with all TPDOs. Lockstep gives the same code path as the wall clock, without the host's wake-ups.
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import json
import resource
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from acrobot_hil.cli.common import with_overrides
from acrobot_hil.cli.emulator import builtin_emulator
from acrobot_hil.config import load_config
from acrobot_hil.runtime import loop as loop_module
from acrobot_hil.runtime.service import RunOptions, run_service

REPO = Path(__file__).resolve().parents[1]
PHASES: tuple[str, ...] = (
    "tail",
    "tpdo_end",
    "heartbeat",
    "decode",
    "policy",
    "tracking",
    "envelope",
    "controller",
    "clamp",
)
PHASES += ("encode", "send", "taps", "predict")


class Probe:
    def __init__(self) -> None:
        self.t: dict[str, list[int]] = {p: [] for p in PHASES}
        self.read_start = 0
        self.thread: list[dict[str, int]] = []  # per run: the loop thread's counters over the loop (_thread_counters)

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        out = self.t[name]
        clock = time.perf_counter_ns

        def timed(*a: Any, **kw: Any) -> Any:
            t0 = clock()
            r = fn(*a, **kw)
            out.append(clock() - t0)
            return r

        return timed


def _thread_counters() -> dict[str, int]:
    """The calling thread's page faults and context switches (``getrusage(RUSAGE_THREAD)``) and the garbage
    collector's collections so far: taken around the loop, they say whether a miss can come from a page fault
    or a collection (both should stay at 0 in a real-time run: mlockall, frozen GC) or from being preempted."""
    ru = resource.getrusage(resource.RUSAGE_THREAD)
    return {
        "minor_faults": ru.ru_minflt,
        "major_faults": ru.ru_majflt,
        "voluntary_switches": ru.ru_nvcsw,
        "involuntary_switches": ru.ru_nivcsw,
        "gc_collections": sum(g["collections"] for g in gc.get_stats()),
    }


def overhead_ns() -> float:
    p = Probe()
    f = p.wrap("tail", lambda: None)
    for _ in range(20000):
        f()
    return float(np.median(p.t["tail"]))


def instrument(loop: Any, probe: Probe) -> None:
    s, pol = loop.sampler, loop.policy
    # The sampler's own references only (the router keeps the unwrapped monitors for its per-frame calls).
    s.tpdo = _Wrapped(s.tpdo, "end_cycle", probe.wrap("tpdo_end", s.tpdo.end_cycle))
    s.heartbeat = _Wrapped(s.heartbeat, "check", probe.wrap("heartbeat", s.heartbeat.check))
    s._decode = probe.wrap("decode", s._decode)
    receive = s._receive_tpdos
    clock = time.perf_counter_ns
    mono = time.monotonic_ns

    def receive_tpdos(t_sync: int) -> bool:
        complete: bool = receive(t_sync)
        if s.t_tpdos_in >= 0:  # from the last TPDO's arrival to the wait's end (monotonic, as t_tpdos_in)
            probe.t["tail"].append(mono() - s.t_tpdos_in)
        return complete

    s._receive_tpdos = receive_tpdos
    pol.step = probe.wrap("policy", pol.step)
    if pol.tracking is not None:
        pol.tracking = _Wrapped(pol.tracking, "check", probe.wrap("tracking", pol.tracking.check))
    pol.envelope = _Wrapped(pol.envelope, "check", probe.wrap("envelope", pol.envelope.check))
    pol.controller = _Wrapped(pol.controller, "torque", probe.wrap("controller", pol.controller.torque))
    pol.guard = _Wrapped(pol.guard, "apply", probe.wrap("clamp", pol.guard.apply))
    loop.rpdo = _Wrapped(loop.rpdo, "payload_into", probe.wrap("encode", loop.rpdo.payload_into))
    pol._after_command = probe.wrap("predict", pol._after_command)
    tp = loop.transport
    rpdo_id = loop.layout.drive_rpdo1.cob_id
    # The loop sends the RPDO through ``_send`` and then runs the taps itself (``CyclicLoop._run``).
    for attr, name in (("_send", "send"), ("_run_taps", "taps")):
        inner, out = getattr(tp, attr), probe.t[name]

        def timed(msg: Any, *a: Any, _inner: Any = inner, _out: list[int] = out) -> None:
            t0 = clock()
            _inner(msg, *a)
            if msg.arbitration_id == rpdo_id and (not a or a[0] == "tx"):
                _out.append(clock() - t0)

        setattr(tp, attr, timed)


class _Wrapped:
    """Forward everything to ``inner`` except one method (slots classes cannot take a patched method)."""

    def __init__(self, inner: Any, name: str, fn: Callable[..., Any]) -> None:
        self._inner, self._name, self._fn = inner, name, fn

    def __getattr__(self, attr: str) -> Any:
        return self._fn if attr == self._name else getattr(self._inner, attr)


# Phases between the last TPDO and the RPDO; the others run after the RPDO (measured, not in the host share).
# ``tpdo_end`` runs after the RPDO in a cycle whose TPDOs all came (``FeedbackSampler.read``), before it otherwise.
BEFORE_RPDO = ("tail", "decode", "policy", "envelope", "controller", "clamp", "encode", "send")


def one_run(args: argparse.Namespace, probe: Probe, path: Path) -> Any:
    child: Any = None
    if args.emulator == "process":
        sys.path.insert(0, str(REPO / "bench"))
        from bench_loop import EmulatorProcess, Plumbing, bench_config

        cfg = bench_config(1000.0, args.duration, realtime=args.realtime)
    else:
        cfg = load_config(REPO / "configs" / "paper.yaml")
        cfg = with_overrides(
            cfg,
            {
                "runtime": {"pacing": args.pacing, "duration": args.duration, "scheduling": {"realtime": False}},
                "emulator": {"clock": args.pacing},
                "bus": {"heartbeat_consumer_ms": 3000},
            },
        )
    overrides: dict[str, Any] = {}
    if args.estimator is not None:
        overrides["estimator"] = {"kind": args.estimator}
    cfg = with_overrides(cfg, overrides)
    real_run = loop_module.CyclicLoop.run

    def run(self: Any) -> Any:
        if not args.no_probes:
            instrument(self, probe)
        before = _thread_counters()
        try:
            if args.cprofile is None:
                return real_run(self)
            prof = cProfile.Profile()
            try:
                return prof.runcall(real_run, self)
            finally:
                prof.dump_stats(str(args.cprofile))
        finally:
            after = _thread_counters()
            probe.thread.append({k: after[k] - before[k] for k in after} | {"cycles": self.cycle})

    loop_module.CyclicLoop.run = run  # type: ignore[method-assign]
    try:
        if args.emulator == "process":
            child = EmulatorProcess(cfg, Plumbing())
            opts = RunOptions(out=path, show_status=False, interface="loopback", channel=child.channel)
        else:
            opts = RunOptions(out=path, show_status=False, emulator_factory=builtin_emulator)
        return run_service(cfg, opts, echo=lambda _l: None)
    finally:
        loop_module.CyclicLoop.run = real_run  # type: ignore[method-assign]
        if child is not None:
            child.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pacing", choices=["lockstep", "wall"], default="lockstep")
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--no-probes", action="store_true", help="only the loop's own host figure, no wrappers")
    ap.add_argument("--estimator", choices=["none", "kalman"], default=None, help="override estimator.kind")
    ap.add_argument("--repeats", type=int, default=1, help="runs; host figures are medians over them")
    ap.add_argument("--cprofile", type=Path, default=None)
    ap.add_argument(
        "--emulator", choices=["thread", "process"], default="thread", help="process: bench_loop's (wall clock)"
    )
    ap.add_argument("--realtime", action="store_true", help="with --emulator process: SCHED_FIFO etc. where permitted")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.emulator == "process":
        args.pacing = "wall"  # the child's emulator runs on the wall clock (bench_loop.bench_config)
    if not (0 < args.duration <= 600 and 1 <= args.repeats <= 20):
        print("error: --duration must be in (0, 600] s and --repeats in 1..20", file=sys.stderr)
        return 2
    probe = Probe()
    out_dir = REPO / "bench" / "out"
    out_dir.mkdir(parents=True, exist_ok=True)
    p50s, p99s, cycles = [], [], 0
    misses: dict[str, float] = {}  # wall clock only: the misses and their largest parts (bench_loop.miss_causes)
    missed: list[list[float]] = []
    for _ in range(args.repeats):
        outcome = one_run(args, probe, out_dir / "profile_loop.mcap")
        if outcome.result is None:
            print(f"error: the run did not reach the loop: {outcome.message}", file=sys.stderr)
            return 1
        host = outcome.result.stats.host_s() * 1e6
        host = host[np.isfinite(host)]
        p50s.append(float(np.percentile(host, 50)))
        p99s.append(float(np.percentile(host, 99)))
        cycles += outcome.result.cycles
        if args.pacing == "wall":
            sys.path.insert(0, str(REPO / "bench"))
            from bench_loop import miss_causes

            st = outcome.result.stats
            flags = st.miss_flags()
            run = {"misses": float(flags.sum()), **miss_causes(st.jitter_s(), st.latency_s(), flags, st.host_s())}
            misses = {k: misses.get(k, 0.0) + v for k, v in run.items()}
            # Each missed slot's parts (µs): wake-up lateness, SYNC → last TPDO in, host share (NaN: none).
            jit, lat, host_s = st.jitter_s() * 1e6, st.latency_s() * 1e6, st.host_s() * 1e6
            missed.extend([float(jit[i]), float(lat[i] - host_s[i]), float(host_s[i])] for i in np.flatnonzero(flags))
    result: dict[str, Any] = {
        "pacing": args.pacing,
        "emulator": args.emulator,
        "estimator": args.estimator or "paper.yaml",
        "repeats": args.repeats,
        "cycles": cycles,
        "probes": not args.no_probes,
        "probe_overhead_ns": overhead_ns(),
        "host_p50_us": float(np.median(p50s)),
        "host_p99_us": float(np.median(p99s)),
        "phases_us": {},
        "misses": misses,
        "missed_slots_us": missed,  # [wake-up lateness, SYNC → last TPDO, host share] per missed slot
        "loop_thread": {k: sum(r[k] for r in probe.thread) for k in probe.thread[0]} if probe.thread else {},
    }
    print(
        f"{args.pacing}, estimator {result['estimator']}, {args.repeats} × {args.duration:g} s, {cycles} cycles; "
        f"host share (last TPDO in → RPDO out) p50 {result['host_p50_us']:.1f} µs, p99 {result['host_p99_us']:.1f} µs"
        + ("" if args.no_probes else f" (probes on, ~{result['probe_overhead_ns']:.0f} ns each)")
    )
    if misses:
        print(
            "  misses {misses:.0f}, by their largest part: wake-up {misses_wake:.0f}, SYNC→last TPDO "
            "{misses_reply:.0f}, host share {misses_host:.0f}, lost slots {misses_lost:.0f}".format(**misses)
        )
    th = result["loop_thread"]
    if th:
        print(
            "  loop thread over {cycles} cycles: {minor_faults} minor / {major_faults} major page faults, "
            "{gc_collections} GC collections, {involuntary_switches} involuntary / {voluntary_switches} voluntary "
            "context switches".format(**th)
        )
    for name in PHASES:
        v = np.asarray(probe.t[name], dtype=float) / 1e3
        if v.size:
            where = "before RPDO" if name in BEFORE_RPDO else "after RPDO"
            result["phases_us"][name] = {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99))}
            print(f"  {name:10s} p50 {np.percentile(v, 50):6.2f} µs  p99 {np.percentile(v, 99):6.2f} µs  {where}")
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
