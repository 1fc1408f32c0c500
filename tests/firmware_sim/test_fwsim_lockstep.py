"""Lockstep run over the bus against an offline reference loop built on ``acrobot_hil.dynamics.advance``.

Reference semantics (``firmware_sim.emulator``): at each SYNC the plant advances one period with
the torque latched at the previous SYNC, then is sampled; the RPDO sent after SYNC k is latched
at SYNC k+1. The emulator's truth must equal the reference to rounding, the TPDOs must equal the
reference quantised to counts, and the truth frames must equal it to float32.
"""

from __future__ import annotations

import math

from fwsim_rig import DRIVE, ENC_FMT, ENCODER, TPDO1_FMT, TPDO2_FMT, Rig, by_id, make_config

from acrobot_hil.cia import DeviceUnits, decode_statusword
from acrobot_hil.dynamics import AcrobotModel, JointState, advance
from firmware_sim import decode_truth


def test_lockstep_trajectory_matches_offline_reference() -> None:
    plant = {"l_p": 0.75, "l_a": 0.5, "m_p": 7.0, "m_a": 8.0, "friction": {"viscous_p": 0.05, "viscous_a": 0.1}}
    cfg = make_config(
        plant={"l_p": 0.75, "l_a": 0.5, "m_p": 7.0, "m_a": 8.0},  # the controller's model...
        emulator={"twin": {"kind": "perfect"}, "plant": plant, "initial": {"theta_p": 0.1, "theta_a": -0.2}},
        bus={"rpdo_timeout_cycles": 1000},
    )
    rig = Rig(cfg)
    try:
        frames = rig.enable()  # the plant is released at the SYNC that enabled operation
        assert decode_statusword(TPDO1_FMT.unpack(bytes(by_id(frames, 0x182)[0].data))[0]).name == ("OPERATION_ENABLED")
        sc = DeviceUnits.from_bus(cfg.bus)
        model = AcrobotModel.from_params(cfg.emulator.plant)  # type: ignore[arg-type]
        period, step = cfg.bus.cycle_period, cfg.sim.step
        s = JointState(0.1, -0.2, 0.0, 0.0)
        tau_prev = 0.0
        max_err = 0.0
        for k in range(400):
            raw = round(300 * math.sin(0.03 * k))  # per-mille; a fixed torque sequence
            rig.rpdo(0x0F, raw)
            frames = rig.sync()
            s = advance(model, s, tau_prev, period, step)  # reference
            truth = rig.emu.truth
            assert truth is not None
            err = max(
                abs(a - b) for a, b in zip((truth.theta_p, truth.theta_a, truth.omega_p, truth.omega_a), s, strict=True)
            )
            max_err = max(max_err, err)
            assert truth.tau == tau_prev
            _sw, pos, torque = TPDO1_FMT.unpack(bytes(by_id(frames, 0x180 + DRIVE)[0].data))
            vel, _ = TPDO2_FMT.unpack(bytes(by_id(frames, 0x280 + DRIVE)[0].data))
            enc_pos, enc_speed = ENC_FMT.unpack(bytes(by_id(frames, 0x180 + ENCODER)[0].data))
            assert pos == sc.rad_to_drive_counts(s.theta_a)
            assert vel == sc.rad_s_to_drive_velocity(s.omega_a)
            assert enc_pos == sc.rad_to_encoder_counts(s.theta_p)
            assert enc_speed == sc.rad_s_to_encoder_speed(s.omega_p)
            assert torque == sc.torque_to_permille(tau_prev)
            tf = decode_truth({f.arbitration_id: bytes(f.data) for f in frames if 0x7A0 <= f.arbitration_id <= 0x7A2})
            assert tf is not None
            decoded = (tf.theta_p, tf.theta_a, tf.omega_p, tf.omega_a)
            assert all(abs(a - b) <= 1e-6 * max(1.0, abs(b)) for a, b in zip(decoded, s, strict=True))
            assert tf.sync_count == truth.sync_count and tf.t is None  # the frames do not carry plant time
            tau_prev = sc.permille_to_torque(raw)
        assert max_err < 1e-12
        assert abs(s.theta_p - 0.1) > 0.05  # the run went somewhere: the comparison is not vacuous
    finally:
        rig.close()


def test_lockstep_with_motor_lag_and_current_limit() -> None:
    cfg = make_config(
        bus={"rpdo_timeout_cycles": 1000},
        emulator={
            "twin": {"kind": "perfect"},
            "motor": {"torque_time_constant": 0.002, "current_limit": 30.0},
            "hold_until_enabled": False,
        },
    )
    rig = Rig(cfg)
    try:
        rig.enable()
        taus = []
        for _ in range(12):
            rig.rpdo(0x0F, 500)  # 50 N·m demanded, 30 A · 1 N·m/A = 30 N·m available
            rig.sync()
            taus.append(rig.emu.motor.torque)
        tau_star = 30.0
        # First-order response to the clamped demand, sampled at the SYNCs after it was latched.
        expected = [tau_star * (1 - math.exp(-0.001 * n / 0.002)) for n in range(1, 12)]
        assert [round(t, 9) for t in taus[1:]] == [round(e, 9) for e in expected]
        assert rig.emu.drive.limit_active
    finally:
        rig.close()
