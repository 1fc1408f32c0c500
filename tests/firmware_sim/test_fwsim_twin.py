"""The realistic twin over the bus: the true plant it resolves, the firmware's velocity (quantised
differences, filtered), seeded encoder noise, the motor's lag and ripple, and the perfect twin frame for frame.

Everything is read from raw frames on the virtual bus (0x6064/0x606C/0x6077 in the drive's TPDOs, the
encoder's TPDO) and compared with the ground truth the emulator publishes.
"""

from __future__ import annotations

import itertools
import json
import math
import random
from typing import Any

import pytest
import yaml
from fwsim_rig import DRIVE, ENC_FMT, ENCODER, TPDO1_FMT, TPDO2_FMT, Rig, by_id, make_config
from perfect_scenarios import DATA, SCENARIOS, run_scenario
from typer.testing import CliRunner

from acrobot_hil.cia import DeviceUnits
from acrobot_hil.cli.app import app
from acrobot_hil.config.emulator import sample_substeps, true_plant
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.dynamics import AcrobotModel

_TWO_PI = 2.0 * math.pi
# Swinging hanging-down (θ_p near π) with a fixed torque sequence: the joints move by many counts per ms.
_SWING = {"theta_p": 2.6, "theta_a": 0.4, "omega_p": 1.0}


def _signed32(u: int) -> int:
    return u - 0x100000000 if u & 0x80000000 else u


def _run(cfg: AcrobotConfig, cycles: int, idle: bool = True, amplitude: int = 200) -> list[dict[str, Any]]:
    """Raw TPDO values and the emulator's truth per SYNC, after enabling (1 ms SYNCs, wall: exactly 1 ms apart),
    under a fixed torque sequence of ``amplitude`` per-mille."""
    rig = Rig(cfg, idle=idle)
    out = []
    try:
        rig.enable()
        wall = cfg.emulator.clock == "wall"
        for k in range(cycles):
            rig.rpdo(0x0F, round(amplitude * math.sin(0.02 * k)))
            if wall:
                rig.advance(0.001)
            frames = rig.sync()
            _sw, pos, torque = TPDO1_FMT.unpack(bytes(by_id(frames, 0x180 + DRIVE)[0].data))
            vel, _mode = TPDO2_FMT.unpack(bytes(by_id(frames, 0x280 + DRIVE)[0].data))
            enc_pos, enc_speed = ENC_FMT.unpack(bytes(by_id(frames, 0x180 + ENCODER)[0].data))
            truth = rig.emu.truth
            assert truth is not None
            out.append(
                {
                    "pos": pos,
                    "vel": vel,
                    "torque": torque,
                    "enc_pos": _signed32(enc_pos),
                    "enc_speed": enc_speed,
                    "truth": truth,
                    "frames": [(f.arbitration_id, bytes(f.data)) for f in frames],
                }
            )
    finally:
        rig.close()
    return out


# ---- config --------------------------------------------------------------------------------------------------
def test_config_show_has_the_realistic_twin_by_default() -> None:
    res = CliRunner().invoke(app, ["config", "show", "configs/paper.yaml"])
    assert res.exit_code == 0, res.output
    emu = yaml.safe_load(res.stdout)["emulator"]
    assert emu["plant"] is None
    twin = emu["twin"]
    assert twin["kind"] == "realistic"
    assert twin["scale"] == {"l_p": 1.01, "l_a": 0.99, "m_p": 0.99, "m_a": 1.01}
    assert (twin["com_fraction_p"], twin["com_fraction_a"], twin["inertia_p"], twin["inertia_a"]) == (
        0.985,
        0.985,
        0.01,
        0.005,
    )
    assert (twin["viscous_p"], twin["viscous_a"], twin["coulomb_p"], twin["coulomb_a"]) == (0.01, 0.02, 0.02, 0.05)
    assert (twin["rotor_inertia"], twin["gear_ratio"]) == (2e-5, 10.0)
    assert emu["sensing"] == {"velocity_sample_time": 0.001, "velocity_filter_tau": 0.001, "angle_noise_counts": 0.0}
    motor = emu["motor"]
    # The dump keeps null (= the twin's default), so a dumped config switched to the perfect twin stays ideal.
    assert (motor["torque_time_constant"], motor["ripple_fraction"], motor["ripple_per_rev"]) == (None, None, 60)
    resolved = AcrobotConfig().emulator.resolved_motor()
    assert (resolved.torque_time_constant, resolved.ripple_fraction) == (2e-4, 0.01)


def test_true_plant_is_the_one_resolver() -> None:
    model = {"l_p": 0.8, "l_a": 0.4, "m_p": 6.0, "m_a": 9.0}
    realistic = true_plant(make_config(plant=model))
    assert (realistic.l_p, realistic.l_a, realistic.m_p, realistic.m_a) == pytest.approx((0.808, 0.396, 5.94, 9.09))
    assert (realistic.com_p, realistic.com_a) == pytest.approx((0.985 * 0.808, 0.985 * 0.396))
    assert (realistic.inertia_p, realistic.inertia_a, realistic.rotor_inertia, realistic.gear_ratio) == (
        0.01,
        0.005,
        2e-5,
        10.0,
    )
    f = realistic.friction
    assert (f.viscous_p, f.viscous_a, f.coulomb_p, f.coulomb_a) == (0.01, 0.02, 0.02, 0.05)
    perfect = make_config(plant=model, emulator={"twin": {"kind": "perfect"}})
    assert true_plant(perfect) == perfect.plant
    hidden = {"l_p": 0.9, "l_a": 0.6, "m_p": 5.0, "m_a": 7.0}
    explicit = make_config(plant=model, emulator={"plant": hidden})  # an explicit true plant wins over the twin
    assert true_plant(explicit) == explicit.emulator.plant
    # ... and it is what the emulator integrates.
    cfg = make_config(plant=model)
    rig = Rig(cfg)
    try:
        assert rig.emu.plant.model == AcrobotModel.from_params(true_plant(cfg))
        assert rig.emu.plant.model != AcrobotModel.from_params(cfg.plant)
    finally:
        rig.close()


def test_sample_time_must_be_whole_steps() -> None:
    with pytest.raises(ValueError, match="velocity_sample_time"):
        make_config(emulator={"step": 3e-4})
    with pytest.raises(ValueError, match="whole number of emulator steps"):
        make_config(sim={"step": 4e-4, "control_rate": 500.0})  # the emulator's step falls back to sim.step
    assert sample_substeps(make_config(sim={"step": 5e-4, "control_rate": 500.0})) == 2


# ---- velocity -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("clock", ["lockstep", "wall"])
def test_velocity_is_the_difference_of_the_reported_counts(clock: str) -> None:
    """Raw filter (τ = 0), SYNC period = sample time: 0x606C_k is exactly (0x6064_k − 0x6064_{k−1})/1 ms and the
    encoder's speed likewise: steps of one count per sample time (1000 counts/s = 0.048 rad/s at the drive), never
    the true velocity."""
    cfg = make_config(
        bus={"rpdo_timeout_cycles": 1000, "sync_timeout_cycles": 1000},
        sim={"initial": _SWING},
        emulator={"clock": clock, "sensing": {"velocity_filter_tau": 0.0}},
    )
    rows = _run(cfg, 300)
    sc = DeviceUnits.from_bus(cfg.bus)
    for prev, row in itertools.pairwise(rows):
        assert row["vel"] == (row["pos"] - prev["pos"]) * 1000
        assert row["enc_speed"] == (row["enc_pos"] - prev["enc_pos"]) * 1000
    vels = sorted({r["vel"] for r in rows})
    assert len(vels) > 20  # the joint did move: the comparison is not vacuous
    assert min(b - a for a, b in itertools.pairwise(vels)) == 1000  # one count per sample time
    assert sc.drive_velocity_to_rad_s(1000) == pytest.approx(0.0479, abs=1e-4)
    exact = [sc.rad_s_to_drive_velocity(r["truth"].omega_a) for r in rows]
    assert sum(r["vel"] != e for r, e in zip(rows, exact, strict=True)) > 0.9 * len(rows)
    # ... yet it measures the true velocity: within a count per sample and half a sample's acceleration.
    assert max(abs(r["vel"] - e) for r, e in zip(rows, exact, strict=True)) < 3000
    enc_exact = [sc.rad_s_to_encoder_speed(r["truth"].omega_p) for r in rows]
    assert sum(r["enc_speed"] != e for r, e in zip(rows, enc_exact, strict=True)) > 0.9 * len(rows)


@pytest.mark.parametrize(
    ("emulator", "bus"),
    [
        # 20 ms periods of 2000 steps of 10 µs: coarsened to 1000 sub-steps of two ticks each
        ({"step": 1e-5, "sensing": {"velocity_filter_tau": 0.0}}, {"cycle_rate": 50.0}),
        # 1 ms periods of 3 sub-steps of 0.33 ms on a 0.3 ms grid: samples (every 0.9 ms) between sub-step ends
        ({"step": 3e-4, "sensing": {"velocity_sample_time": 9e-4, "velocity_filter_tau": 0.0}}, {"cycle_rate": 1000.0}),
    ],
    ids=["coarsened", "misaligned"],
)
def test_velocity_off_the_grid_still_measures_the_joint(emulator: dict[str, Any], bus: dict[str, Any]) -> None:
    """Sub-steps that are not one tick each: samples are taken at their instants from interpolated angles."""
    cfg = make_config(
        bus={"rpdo_timeout_cycles": 1000} | bus,
        sim={"initial": _SWING},
        emulator=emulator,
    )
    rows = _run(cfg, 40)
    sc = DeviceUnits.from_bus(cfg.bus)
    errors = [abs(sc.drive_velocity_to_rad_s(r["vel"]) - r["truth"].omega_a) for r in rows]
    enc_errors = [abs(sc.encoder_speed_to_rad_s(r["enc_speed"]) - r["truth"].omega_p) for r in rows]
    assert max(errors) < 0.12 and max(enc_errors) < 0.2  # two counts per sample and the sample's lag
    assert max(abs(r["truth"].omega_a) for r in rows) > 0.3  # the elbow did move, by several counts per sample


def test_filter_step_response() -> None:
    """A velocity step (the links spin rigidly at 10 rad/s, no gravity to speak of, from the release on): the
    encoder's speed follows 10·(1 − e^(−kT/τ)) (default τ = T = 1 ms) to within its one-count quantum."""
    spin = 10.0
    cfg = make_config(
        bus={"rpdo_timeout_cycles": 1000},
        emulator={
            "plant": {"l_p": 0.75, "l_a": 0.5, "m_p": 7.0, "m_a": 8.0, "g": 1e-9},
            "initial": {"theta_p": 0.0, "theta_a": 0.0, "omega_p": spin, "omega_a": 0.0},
        },
    )
    rows = _run(cfg, 8, amplitude=0)
    sc = DeviceUnits.from_bus(cfg.bus)
    quantum = sc.encoder_speed_to_rad_s(1000)  # one count per ms: 0.096 rad/s
    speeds = [sc.encoder_speed_to_rad_s(r["enc_speed"]) for r in rows]
    expected = [spin * (1.0 - math.exp(-(k + 1))) for k in range(len(rows))]
    for got, want in zip(speeds, expected, strict=True):
        assert abs(got - want) <= quantum
    assert speeds[0] < 0.7 * spin  # one sample in: 63 %, not the step
    assert all(abs(r["truth"].omega_p - spin) < 1e-6 for r in rows)  # the truth stepped at once
    assert all(r["vel"] == 0 for r in rows)  # the elbow does not move relative to the link


# ---- noise ----------------------------------------------------------------------------------------------------
def _noise_cfg(seed: int, counts: float, clock: str = "lockstep") -> AcrobotConfig:
    return make_config(
        bus={"rpdo_timeout_cycles": 1000, "sync_timeout_cycles": 1000},
        sim={"initial": _SWING},
        emulator={"clock": clock, "sensing": {"angle_noise_counts": counts}, "faults": {"seed": seed}},
    )


def test_encoder_noise_is_seeded() -> None:
    clean = _run(_noise_cfg(7, 0.0), 200)
    noisy = _run(_noise_cfg(7, 3.0), 200)
    again = _run(_noise_cfg(7, 3.0), 200)
    other = _run(_noise_cfg(8, 3.0), 200)
    assert [r["frames"] for r in noisy] == [r["frames"] for r in again]
    assert [r["pos"] for r in noisy] != [r["pos"] for r in other]
    # The noise does not touch the plant (truth) but is in the counts, about 3 counts std.
    assert [r["truth"] for r in noisy] == [r["truth"] for r in clean]
    diff = [n["pos"] - c["pos"] for n, c in zip(noisy, clean, strict=True)]
    mean = sum(diff) / len(diff)
    std = math.sqrt(sum((d - mean) ** 2 for d in diff) / len(diff))
    assert 2.4 < std < 3.6
    enc = [n["enc_pos"] - c["enc_pos"] for n, c in zip(noisy, clean, strict=True)]
    assert sum(d != 0 for d in enc) > 0.7 * len(enc)


def _jittered_wall_run(idle: bool) -> tuple[list[list[tuple[int, bytes]]], int]:
    """Wall mode, realistic twin with noise: RPDOs mid-cycle, SYNCs 0.6-1.8 periods apart (seeded). The PDO and
    truth frames per SYNC (heartbeats, whose order depends on polling, left out) and the RK4 steps run inside
    SYNC handlers."""
    cfg = _noise_cfg(3, 2.0, clock="wall")
    rig = Rig(cfg, idle=idle)
    try:
        rig.enable()
        rng = random.Random(5)
        period, arrival, out = cfg.bus.cycle_period, rig.clock.t, []
        for k in range(150):
            rig.clock.t = arrival + 0.3 * period
            rig.rpdo(0x0F, round(250 * math.cos(0.1 * k)))
            arrival += period * rng.uniform(0.6, 1.8)
            rig.clock.t = arrival
            out.append([(f.arbitration_id, bytes(f.data)) for f in rig.sync() if not 0x700 <= f.arbitration_id < 0x780])
        return out, rig.emu.counters.sync_substeps
    finally:
        rig.close()


def test_wall_mode_realistic_results_do_not_depend_on_idle_time() -> None:
    """Ticks computed ahead and dropped at each command change take their velocity samples and noise draws with
    them: with or without idle work, the same frames."""
    ahead, in_handler_ahead = _jittered_wall_run(idle=True)
    none, in_handler_none = _jittered_wall_run(idle=False)
    assert ahead == none
    assert in_handler_ahead < in_handler_none // 4  # idle work did compute (and drop) ticks ahead
    assert len({f for cycle in ahead for f in cycle if f[0] == 0x282}) > 50  # the velocity moved


# ---- motor ----------------------------------------------------------------------------------------------------
def test_current_loop_lag_in_0x6077_and_ripple_in_the_truth() -> None:
    """40 N·m held from the first cycle: 0x6077 (the measured current) shows the 0.2 ms lag after one 1 ms cycle,
    40·(1 − e^−5) = 39.73 N·m = 397 ‰; the truth's torque carries the ripple 40·(1 + 0.01·sin(60·θ_a))."""
    cfg = make_config(bus={"rpdo_timeout_cycles": 1000}, sim={"initial": _SWING})
    rig = Rig(cfg)
    try:
        rig.enable()
        torques, truths = [], []
        for _ in range(200):
            rig.rpdo(0x0F, 400)
            frames = rig.sync()
            torques.append(TPDO1_FMT.unpack(bytes(by_id(frames, 0x180 + DRIVE)[0].data))[2])
            assert rig.emu.truth is not None
            truths.append(rig.emu.truth)
    finally:
        rig.close()
    assert torques[:3] == [0, 397, 400]  # latched at the next SYNC, then the lag, then settled
    ripple = [t.tau / 40.0 - 1.0 for t in truths[3:]]
    # θ_a at the last sub-step's start is within |ω_a|·0.1 ms of the sampled one.
    for r, t in zip(ripple, truths[3:], strict=True):
        assert abs(r - 0.01 * math.sin(60 * t.theta_a)) < 1e-4 * (1.0 + abs(t.omega_a))
    assert max(ripple) > 0.008 and min(ripple) < -0.008  # θ_a swept several ripple periods


# ---- the perfect twin -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_perfect_twin_reproduces_the_recorded_frames(name: str) -> None:
    """``twin.kind: perfect``: every frame as the emulator sent it before the twin existed (recorded digests)."""
    expected = json.loads(DATA.read_text())[name]
    got = run_scenario(SCENARIOS[name])
    first_bad = next((k for k, (a, b) in enumerate(zip(got, expected, strict=True)) if a != b), None)
    assert first_bad is None, f"{name}: frames differ from cycle {first_bad} on"


def test_a_dumped_realistic_config_switched_to_perfect_has_an_ideal_motor() -> None:
    # CLI overrides and test helpers re-validate model_dump(): the twin's motor defaults must survive that
    # round trip as "the twin's default", not as the realistic values now marked as set.
    from acrobot_hil.cli.common import with_overrides

    cfg = with_overrides(AcrobotConfig(), {"emulator": {"lockstep_sync_timeout_s": 3.0}})
    perfect = with_overrides(cfg, {"emulator": {"twin": {"kind": "perfect"}}})
    motor = perfect.emulator.resolved_motor()
    assert (motor.torque_time_constant, motor.ripple_fraction) == (0.0, 0.0)
    explicit = with_overrides(perfect, {"emulator": {"motor": {"ripple_fraction": 0.02}}})
    assert explicit.emulator.resolved_motor().ripple_fraction == 0.02
