"""Joint conversion, torque scaling, stats, scheduling fallback and signal routing."""

from __future__ import annotations

import math
import os
import signal
import time

import numpy as np
import pytest

from acrobot_hil.bus import open_transport
from acrobot_hil.command import TorqueScale
from acrobot_hil.config import AcrobotConfig
from acrobot_hil.config.runtime import JointCalibration, Scheduling
from acrobot_hil.control import make_controller
from acrobot_hil.dynamics import JointState
from acrobot_hil.joint import JointConverter, JointScale
from acrobot_hil.runtime.layout import BusLayout
from acrobot_hil.runtime.loop import CyclicLoop
from acrobot_hil.runtime.scheduling import setup_realtime, sleep_until
from acrobot_hil.runtime.signals import StopRequest, stop_on_signals
from acrobot_hil.runtime.stats import CycleStats


def test_joint_scale_sign_offset_and_inverse() -> None:
    cal = JointCalibration(sign=-1, offset_deg=5.0)
    j = JointScale.from_config(4096, cal)
    assert j.angle(-1024) == pytest.approx(math.pi / 2 - math.radians(5.0))
    assert j.rate(2048) == pytest.approx(-math.pi)
    for angle in (-1.0, 0.0, 0.3, 2.5):
        assert abs(j.angle(j.counts(angle)) - angle) <= j.rad_per_count / 2 + 1e-12
    with pytest.raises(ValueError, match="counts_per_rev"):
        JointScale.from_config(0, cal)


def test_converter_quantises_to_the_encoder_resolution() -> None:
    conv = JointConverter(JointScale(1 << 16), JointScale(1 << 14, sign=-1))
    s = JointState(0.1234567, -0.7654321, 1.1111111, -2.2222222)
    q = conv.quantise(s)
    steps = (2 * math.pi / (1 << 16), 2 * math.pi / (1 << 14))
    assert abs(q.theta_p - s.theta_p) <= steps[0] / 2 and q.theta_p != s.theta_p
    assert abs(q.theta_a - s.theta_a) <= steps[1] / 2
    assert abs(q.omega_a - s.omega_a) <= steps[1] / 2


def test_torque_scale_rounds_saturates_and_rejects_nan() -> None:
    ts = TorqueScale(rated_torque=50.0)
    assert ts.resolution == 0.05
    assert ts.to_permille(12.34) == 247
    assert ts.to_permille(-12.34) == -247
    assert ts.to_permille(1e9) == 32767 and ts.to_permille(-1e9) == -32768
    assert ts.to_permille(math.nan) == 0
    assert ts.to_newton_metre(247) == pytest.approx(12.35)
    with pytest.raises(ValueError):
        TorqueScale(0.0)


def test_cycle_stats_percentiles_and_growth() -> None:
    st = CycleStats(16)
    for i in range(100):
        st.record(i * 1000, 2 * i * 1000, miss=i in (50, 51, 99))
    s = st.summary()
    assert s.cycles == 100 and s.misses == 3
    assert s.jitter.max == pytest.approx(99e-6)
    assert s.latency.p50 == pytest.approx(float(np.percentile(2e-6 * np.arange(100), 50)))
    assert st.consecutive_misses == 1
    assert "deadline misses  3" in "\n".join(s.lines())


def test_cycle_stats_host_share_skips_cycles_without_tpdos() -> None:
    st = CycleStats(16)
    for i in range(40):  # grows past its capacity: the host column must grow with the others
        st.record(0, 10_000, False, -1 if i % 10 == 3 else 1000 * (i + 1))
    host = st.host_s()
    assert host.size == 40 and int(np.isnan(host).sum()) == 4
    assert np.isnan(host[3]) and host[4] == pytest.approx(5e-6)
    s = st.summary()
    assert s.host is not None
    assert s.host.max == pytest.approx(40e-6)
    assert s.host.p50 == pytest.approx(float(np.nanpercentile(host, 50)))
    assert any(line.startswith("TPDO→RPDO") for line in s.lines())


def test_cycle_stats_lost_slots_keep_their_lateness_and_no_latency() -> None:
    period = 1_000_000
    st = CycleStats(16)
    st.record(10_000, 200_000, False)
    # Woke 3.4 periods late: slots 0..2 are lost (3.4, 2.4, 1.4 periods late), the resumed cycle 0.4.
    st.record_lost(3_400_000, 3, period)
    st.record(400_000, 300_000, False)
    assert st.n == 5 and st.lost == 3 and st.misses == 3
    assert st.jitter_s()[1:4] == pytest.approx([3.4e-3, 2.4e-3, 1.4e-3])
    latency = st.latency_s()
    assert np.isnan(latency[1:4]).all() and latency[0] == pytest.approx(2e-4)
    assert st.miss_flags().tolist() == [False, True, True, True, False]
    s = st.summary()
    assert s.jitter.max == pytest.approx(3.4e-3)  # the stall, not a one-period cap
    assert s.latency.max == pytest.approx(3e-4) and s.latency.p50 == pytest.approx(2.5e-4)  # no fake 0s
    assert s.lost == 3 and "(3 lost slots)" in "\n".join(s.lines())


def test_cycle_stats_a_stall_counts_as_consecutive_misses_and_grows() -> None:
    st = CycleStats(16)
    st.record(0, 1, True)
    st.record_lost(100_000_000, 100, 1_000_000)  # one 100-slot stall: past the capacity in one go
    assert st.consecutive_misses == 101 and st.n == 101
    assert st.jitter_s()[-1] == pytest.approx(1e-3) and np.isnan(st.latency_s()[1:]).all()
    st.record(0, 1, False)
    assert st.consecutive_misses == 0 and st.misses == 101 and st.n == 102


def test_sleep_until_is_absolute() -> None:
    start = time.monotonic_ns()
    deadline = start + 3_000_000
    sleep_until(deadline)
    assert time.monotonic_ns() >= deadline
    sleep_until(start)  # a past deadline returns at once
    # With a spin, the sleep ends early and the busy-wait covers the rest: never before the deadline.
    spun = time.monotonic_ns() + 200_000
    sleep_until(spun, spin_ns=100_000)
    assert time.monotonic_ns() >= spun
    spun = time.monotonic_ns() + 50_000
    sleep_until(spun, spin_ns=100_000)  # spin longer than the wait: all spin, still not early
    assert time.monotonic_ns() >= spun


def test_realtime_fallback_warns_once_and_restores() -> None:
    warnings: list[str] = []
    before = (os.sched_getscheduler(0), os.sched_getaffinity(0))
    rt = setup_realtime(Scheduling(cpu=4095, lock_memory=False, freeze_gc=True), warnings.append)
    try:
        assert len(warnings) == 1 and "CPU affinity 4095" in warnings[0]
        assert "frozen GC" in rt.applied
    finally:
        rt.restore()
    assert (os.sched_getscheduler(0), os.sched_getaffinity(0)) == before
    assert setup_realtime(Scheduling(realtime=False), warnings.append).applied == []
    assert len(warnings) == 1


def test_signal_sets_stop_request_and_handlers_come_back() -> None:
    old = signal.getsignal(signal.SIGTERM)
    stop = StopRequest()
    with stop_on_signals(stop):
        os.kill(os.getpid(), signal.SIGTERM)
        deadline = time.monotonic() + 2.0
        while not stop.requested and time.monotonic() < deadline:
            time.sleep(0.001)
        assert stop.reason == "received SIGTERM" and not stop.urgent
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
        assert stop.urgent
    assert signal.getsignal(signal.SIGTERM) is old


def test_stop_sequence_phases_and_shortcuts() -> None:
    from acrobot_hil.cia import State
    from acrobot_hil.runtime.stop import CW_DISABLE, CW_ENABLE, CW_QUICK_STOP, Phase, StopSequence

    seq = StopSequence(torque_off_cycles=2, timeout_cycles=10)
    seq.begin(100, State.OPERATION_ENABLED)
    assert [seq.step(100 + i, State.OPERATION_ENABLED) for i in range(2)] == [(CW_ENABLE, 0.0)] * 2
    assert seq.phase is Phase.QUICK_STOP
    assert seq.step(102, State.OPERATION_ENABLED) == (CW_QUICK_STOP, 0.0)
    assert seq.step(103, State.QUICK_STOP_ACTIVE) == (CW_QUICK_STOP, 0.0)
    assert seq.phase is Phase.DISABLE
    seq.step(104, State.SWITCH_ON_DISABLED)
    assert seq.step(105, State.SWITCH_ON_DISABLED) == (CW_DISABLE, 0.0)
    assert seq.phase is Phase.DONE
    assert [p for p, _ in seq.history] == [Phase.TORQUE_OFF, Phase.QUICK_STOP, Phase.DISABLE, Phase.DONE]
    faulted = StopSequence(torque_off_cycles=5, timeout_cycles=10)
    faulted.begin(7, State.FAULT)
    assert faulted.phase is Phase.DISABLE  # the drive already removed the torque
    silent = StopSequence(torque_off_cycles=5, timeout_cycles=500)
    silent.begin(0, None, urgent=True)
    steps = 0
    while silent.phase is not Phase.DONE and steps < 50:
        silent.step(steps, None, urgent=True)
        steps += 1
    assert steps <= 4  # no feedback: every phase once, without waiting for confirmation


def _loop_for_plausibility() -> CyclicLoop:
    cfg = AcrobotConfig()
    transport = open_transport("virtual", "plausibility-unit")
    loop = CyclicLoop(
        cfg,
        BusLayout.from_config(cfg.bus),
        transport,
        make_controller("none", cfg),
        lockstep=True,
        stop=StopRequest(),
    )
    transport.close()
    return loop


def test_plausibility_is_judged_over_the_time_since_the_last_accepted_sample() -> None:
    # A link turning at 20 rad/s moves 0.1 rad in 5 ms. After four samples were lost, the next one
    # is 5 cycles on: it must be accepted, or every later sample is rejected while the last torque is held.
    loop = _loop_for_plausibility()
    sampler = loop.sampler
    T, w = loop.period, 20.0
    assert sampler.max_step < w * 5 * T  # one period's tolerance would reject it
    sampler._prev, sampler._prev_cycle = JointState(0.0, 0.0, 0.0, w), 100
    assert sampler.plausible(JointState(0.0, w * 5 * T, 0.0, w), 105)
    assert sampler.glitches == 0
    # A genuine glitch (a jump its rate does not explain) is still caught right after a gap.
    assert not sampler.plausible(JointState(0.5, w * 5 * T, 0.0, w), 105)
    assert sampler.glitches == 1
    reason = loop.safety.events[-1].reason
    assert loop.safety.events[-1].kind == "encoder_glitch" and "in 5 cycles" in reason
