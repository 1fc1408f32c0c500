"""Wall-clock mode: the plant is integrated ahead in idle time on a fixed tick grid (``firmware_sim.emulator``).

Everything runs on the rig's manual clock. The reference is an independent tick loop built on
``acrobot_hil.dynamics.rk4_step``: tick n at w0 + n·h; a change of the torque input at wall time w
(a SYNC, an SDO controlword) acts from tick floor((w - w0)/h) + 1 on, and a SYNC at w samples
tick floor((w - w0)/h), the last one at or before w.
"""

from __future__ import annotations

import math
import random

import pytest
from fwsim_rig import ENC_FMT, ENCODER, Rig, by_id, make_config, wall_ticks

from acrobot_hil.cia import DeviceUnits, sync_message
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.dynamics import AcrobotModel, JointState, rk4_step
from acrobot_hil.dynamics.disturbance import tip_force_at

TAU_LAG = 0.002


def _wall_config() -> AcrobotConfig:
    plant = {"l_p": 0.75, "l_a": 0.5, "m_p": 7.0, "m_a": 8.0, "friction": {"viscous_p": 0.05, "viscous_a": 0.1}}
    return make_config(
        bus={"rpdo_timeout_cycles": 1000, "sync_timeout_cycles": 1000},
        emulator={
            "twin": {"kind": "perfect"},
            "clock": "wall",
            "plant": plant,
            "initial": {"theta_p": 0.1, "theta_a": -0.2},
            "motor": {"torque_time_constant": TAU_LAG},
            "disturbances": [{"t_start": 0.02, "t_end": 0.05, "fx": 15.0}],
        },
    )


class TickReference:
    """The plant on the tick grid, torque input switched at the tick after each change."""

    def __init__(self, cfg: AcrobotConfig, wall0: float) -> None:
        assert cfg.emulator.plant is not None
        self.model = AcrobotModel.from_params(cfg.emulator.plant)
        self.pushes = cfg.emulator.disturbances or ()
        self.h, self.wall0 = cfg.sim.step, wall0
        self.kt = cfg.emulator.motor.torque_constant * cfg.emulator.plant.gear_ratio
        self.n, self.s, self.i, self.demand = 0, JointState(0.1, -0.2, 0.0, 0.0), 0.0, 0.0

    def tick_at(self, wall: float) -> int:
        return math.floor((wall - self.wall0) / self.h + 1e-6)

    def run_to(self, n: int) -> None:
        while self.n < n:
            self.i += (self.demand / self.kt - self.i) * (1.0 - math.exp(-self.h / TAU_LAG))
            fx, fy = tip_force_at(self.pushes, self.n * self.h)
            self.s = rk4_step(self.model, self.s, self.kt * self.i, self.h, fx, fy)
            self.n += 1

    def change_at(self, wall: float, demand: float, cut: bool = False) -> tuple[JointState, float]:
        """Input change at ``wall``: (state, current) of the tick sampled there, then the switch."""
        j = self.tick_at(wall)
        self.run_to(j)
        sampled = (self.s, self.i)
        self.run_to(j + 1)  # the step in progress finishes with the old input
        self.demand = demand
        if cut:
            self.i = 0.0
        return sampled


def _close(a: tuple[float, ...], b: tuple[float, ...], tol: float = 1e-12) -> bool:
    return all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


def test_wall_sync_samples_the_plant_at_its_arrival_time() -> None:
    cfg = _wall_config()
    rig = Rig(cfg)
    try:
        rig.enable()  # released at the SYNC that enabled operation: tick 0 at the rig's clock now
        ref = TickReference(cfg, rig.clock.t)
        sc = DeviceUnits.from_bus(cfg.bus)
        rng = random.Random(7)
        period, h = cfg.bus.cycle_period, cfg.sim.step
        arrival = rig.clock.t
        late_in_handler = 0
        for k in range(120):
            raw = round(300 * math.sin(0.05 * k))
            rig.clock.t = arrival + rng.uniform(0.1, 0.5) * period
            rig.rpdo(0x0F, raw)  # between SYNCs: pending, no change of the input
            # Early, on time, late within the lead, and late past what idle time computed ahead.
            arrival += period * (1.0 + rng.choice([-0.35, -0.04, 0.0, 0.07, 0.6, 1.5]))
            rig.clock.t = arrival
            before = rig.emu.counters.sync_substeps
            frames = rig.sync()
            late_in_handler += rig.emu.counters.sync_substeps > before
            s_ref, i_ref = ref.change_at(arrival, sc.permille_to_torque(raw))
            truth = rig.emu.truth
            assert truth is not None and truth.t is not None  # the emulator's own samples carry plant time
            got = (truth.theta_p, truth.theta_a, truth.omega_p, truth.omega_a)
            assert _close(got, tuple(s_ref)), f"cycle {k}: {got} != {tuple(s_ref)}"
            assert -1e-9 <= arrival - ref.wall0 - truth.t < h  # the sample is at most one sub-step old
            assert abs(truth.tau - ref.kt * i_ref) < 1e-12
            enc_pos, enc_speed = ENC_FMT.unpack(bytes(by_id(frames, 0x180 + ENCODER)[0].data))
            assert enc_pos == sc.rad_to_encoder_counts(s_ref.theta_p)
            assert enc_speed == sc.rad_s_to_encoder_speed(s_ref.omega_p)
        assert late_in_handler > 0  # the late-SYNC path ran too
        assert abs(ref.s.theta_p - 0.1) > 0.01  # the run went somewhere
    finally:
        rig.close()


def test_sync_reply_does_not_integrate_the_period_when_idle_time_ran_ahead() -> None:
    cfg = _wall_config()
    rig = Rig(cfg)
    try:
        rig.enable()
        emu, period = rig.emu, cfg.bus.cycle_period
        per_period = round(period / cfg.sim.step)
        arrival = rig.clock.t
        for k, jitter in enumerate([0.0, -0.3, 0.08, 0.0, -0.05, 0.1] * 5):
            rig.clock.t = arrival + 0.4 * period
            rig.rpdo(0x0F, 200 + 10 * k)
            arrival += period * (1.0 + jitter)
            rig.clock.t = arrival
            rig.pump()  # idle time before the SYNC: the ticks up to it and past it are computed
            assert wall_ticks(emu).frontier > wall_ticks(emu).tick_at(arrival)
            before = emu.plant.substeps
            emu.process_frame(sync_message())  # the SYNC handler alone, no idle work after it
            assert emu.plant.substeps == before, f"cycle {k}: RK4 inside the SYNC handler"
            rig.pump()
        assert emu.counters.sync_substeps == 0
        # Control: with no idle time since the last SYNC, the handler integrates the whole gap itself.
        ticks = wall_ticks(emu)
        arrival += period
        rig.clock.t = arrival
        emu.process_frame(sync_message())  # no pump after it: nothing computed ahead past tick j+1
        assert ticks.frontier == ticks.tick_at(arrival) + 1
        arrival += 2 * period
        rig.clock.t = arrival
        expected = ticks.tick_at(arrival) + 1 - ticks.frontier
        before = emu.plant.substeps
        emu.process_frame(sync_message())
        assert emu.plant.substeps - before == expected >= 2 * per_period - 1
        assert emu.counters.sync_substeps == expected
    finally:
        rig.close()


@pytest.mark.parametrize("last_raw", [400, 0])  # 0: the demand is zero already, the lagging current is not
def test_sdo_disable_between_syncs_acts_from_the_next_tick(last_raw: int) -> None:
    cfg = _wall_config()
    rig = Rig(cfg)
    try:
        rig.enable()
        ref = TickReference(cfg, rig.clock.t)
        sc = DeviceUnits.from_bus(cfg.bus)
        period = cfg.bus.cycle_period
        arrival = rig.clock.t
        for raw in (400, 400, 400, 400, last_raw):
            rig.rpdo(0x0F, raw)
            arrival += period
            rig.clock.t = arrival
            rig.sync()  # idle time ran ahead past the next SYNC each time
            ref.change_at(arrival, sc.permille_to_torque(raw))
        assert abs(ref.i) > 1.0  # current still flowing when the power stage is switched off
        t_off = arrival + 0.43 * period
        rig.clock.t = t_off
        rig.sdo().write_int(0x6040, 0, "u16", 0x07)  # disable operation: demand 0, power stage off now
        assert rig.emu.drive.demand == 0.0
        ref.change_at(t_off, 0.0, cut=True)
        for _ in range(3):
            arrival += period
            rig.clock.t = arrival
            rig.sync()
            s_ref, i_ref = ref.change_at(arrival, 0.0)
            truth = rig.emu.truth
            assert truth is not None
            assert _close((truth.theta_p, truth.theta_a, truth.omega_p, truth.omega_a), tuple(s_ref))
            assert truth.tau == 0.0 == i_ref
        # Had the cut acted at the SYNC instead, the state would differ from the reference by far more.
        assert abs(ref.s.omega_a) > 1e-3
    finally:
        rig.close()


def _run_schedule(idle: bool) -> tuple[list[tuple[float, ...]], int, int]:
    cfg = _wall_config()
    rig = Rig(cfg, idle=idle)
    try:
        rig.enable()
        rng = random.Random(11)
        period, arrival, out = cfg.bus.cycle_period, rig.clock.t, []
        for k in range(60):
            rig.clock.t = arrival + 0.3 * period
            rig.rpdo(0x0F, round(250 * math.cos(0.1 * k)))
            arrival += period * rng.uniform(0.6, 1.8)
            rig.clock.t = arrival
            rig.sync()
            t = rig.emu.truth
            assert t is not None and t.t is not None
            out.append((t.t, t.theta_p, t.theta_a, t.omega_p, t.omega_a, t.tau))
        return out, rig.emu.counters.sync_substeps, rig.emu.plant.substeps
    finally:
        rig.close()


def test_results_do_not_depend_on_idle_time() -> None:
    ahead, in_handler_ahead, _ = _run_schedule(idle=True)
    none, in_handler_none, total_none = _run_schedule(idle=False)
    assert ahead == none  # bit for bit: only where the RK4 ran differs
    assert in_handler_none == total_none > 0  # with no idle time, every tick is computed in a SYNC handler
    assert in_handler_ahead < in_handler_none // 4
