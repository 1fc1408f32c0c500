"""The reporter: a cycle's data → topic records (and the status line), after the RPDO is out.

Nothing here runs before the RPDO, so it adds nothing to SYNC→RPDO. The frame tap only keeps
references during the cycle; the records are built in ``cycle`` once the command has left.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import can

from acrobot_hil.command import TorqueScale
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics import AcrobotModel, com_state
from acrobot_hil.estimation.report import estimate_messages, estimate_sources, has_estimates
from acrobot_hil.recorder import topics
from acrobot_hil.runtime.feedback import Feedback, Truth
from acrobot_hil.runtime.policy import Decision, state_name
from acrobot_hil.runtime.sampler import Sample
from acrobot_hil.safety import SafetyLog

LogFn = Callable[[str, float, dict[str, Any]], None]


def run_topics(cfg: AcrobotConfig, controller: Controller, builtin: bool) -> tuple[str, ...]:
    """What ``CyclicLoop`` (and the service around it) writes in a run that boots: declare exactly these.

    /acrobot/disturbance is not among them: its schema is the Cartesian tip force (N) that ``sim`` applies,
    and no stage of a run estimates that; the joint-torque disturbance estimates (N·m) of the Kalman stage
    and of the MPC's observer are on /acrobot/estimate. /emulator/truth: the built-in emulator hands it
    over in process; on a named bus only an emulator that sends truth frames (``emulator.truth_frames``,
    which a real rig's config sets false) provides it."""
    names = [
        topics.STATE,
        topics.COMMAND,
        topics.COM,
        topics.LOOP_TIMING,
        topics.DRIVE_STATUS,
        topics.SAFETY_EVENTS,
    ]
    if cfg.runtime.log_frames:
        names.append(topics.CAN_FRAMES)
    if builtin or cfg.emulator.truth_frames:
        names.append(topics.EMULATOR_TRUTH)
    if has_estimates(controller):
        names.append(topics.ESTIMATE)
    return topics.declared(names)


class Reporter:
    def __init__(
        self,
        cfg: AcrobotConfig,
        controller: Controller,
        safety: SafetyLog,
        log: LogFn | None,
        declared: tuple[str, ...] | None,
    ) -> None:
        self._log, self.safety = log, safety
        self._log_frames_on = cfg.runtime.log_frames
        self.torque_scale = TorqueScale(cfg.bus.rated_torque)
        # The CoM is the host's view: the controller's model on the measured state (the law's own, if it has one).
        self._com_model = AcrobotModel.from_params(cfg.controller_model)
        self._kalman, self._observer = estimate_sources(controller)
        self._law: Any = self._kalman.inner if self._kalman is not None else controller
        # A truth frame from an emulator the log did not declare is not logged (it must not raise in the loop).
        self._log_truth = declared is None or topics.EMULATOR_TRUTH in declared
        self._frames: list[tuple[can.Message, str, float]] = []  # frame, direction, bus time (s)
        self.t = 0.0  # the time of the last cycle reported: truth frames routed before the next one get it
        self.wire: dict[str, int | float | None] = {}  # this cycle's wire_bits and bus_load (the loop's BusMeter)

    def frame_tap(self, msg: can.Message, direction: str) -> None:
        """Transport tap: keep a reference only; the loop turns it into a record after the RPDO.

        One bus clock for both directions: a received frame has the bus's receive timestamp (UNIX time on
        SocketCAN and the virtual bus); a sent one is stamped here, right after the send, on the same clock
        (its own ``timestamp`` is 0, and a reused message object must not carry a later send's time)."""
        self._frames.append((msg, direction, time.time() if direction == "tx" else msg.timestamp))

    def on_truth(self, t: Truth) -> None:
        if self._log is not None and self._log_truth:
            self._log(
                topics.EMULATOR_TRUTH,
                self.t,
                {
                    "theta_p": t.theta_p,
                    "theta_a": t.theta_a,
                    "omega_p": t.omega_p,
                    "omega_a": t.omega_a,
                    "tau_applied": t.tau,
                },
            )

    def cycle(self, t: float, s: Sample, d: Decision, fb: Feedback, jitter: float, latency: float, miss: bool) -> None:
        """The cycle's records: safety events first, then state, command, timing, drive, CoM, estimates, frames."""
        self.t = t
        log = self._log
        frames, self._frames = self._frames, []
        for event in self.safety.drain():
            if log is not None:
                log(
                    topics.SAFETY_EVENTS,
                    t,
                    {"kind": event.kind, "reason": event.reason, "cycle": event.cycle, "trip": event.trip},
                )
        if log is None:
            return
        st = s.state
        log(
            topics.STATE,
            t,
            {"theta_p": st.theta_p, "theta_a": st.theta_a, "omega_p": st.omega_p, "omega_a": st.omega_a},
        )
        log(topics.COMMAND, t, {"tau_a": d.torque, "tau_raw": d.torque_raw})
        log(
            topics.LOOP_TIMING,
            t,
            {"cycle": s.cycle, "wakeup_jitter": jitter, "sync_to_rpdo": latency, "deadline_miss": miss, **self.wire},
        )
        log(
            topics.DRIVE_STATUS,
            t,
            {
                "statusword": fb.statusword,
                "state": state_name(s.drive_state),
                "mode_display": fb.mode_display,
                "torque_actual": self.torque_scale.to_newton_metre(fb.torque_actual),
                "emcy_code": fb.last_emcy,
            },
        )
        # Every law: the CoM of the measured state; T_s, R_s only where the law has virtual inputs (Kapitza).
        c = com_state(self._com_model, st.theta_p, st.theta_a, st.omega_p, st.omega_a)
        virtual = self._law.telemetry()
        t_s, r_s = (virtual.T_s, virtual.R_s) if virtual is not None else (None, None)
        log(
            topics.COM,
            t,
            {"theta_s": c.theta_s, "r_s": c.r_s, "omega_s": c.omega_s, "r_dot": c.r_dot, "T_s": t_s, "R_s": r_s},
        )
        for msg in estimate_messages(self._kalman, self._observer):
            log(topics.ESTIMATE, t, msg)
        self._write_frames(t, frames)

    def flush_frames(self, t: float) -> None:
        """Log the frames the tap has collected so far (boot failures, the closing NMT frames)."""
        frames, self._frames = self._frames, []
        self._write_frames(t, frames)

    def _write_frames(self, t: float, frames: list[tuple[can.Message, str, float]]) -> None:
        log = self._log
        if log is not None and self._log_frames_on:
            for msg, direction, bus_time in frames:
                log(
                    topics.CAN_FRAMES,
                    t,
                    {
                        "arbitration_id": msg.arbitration_id,
                        "is_extended": msg.is_extended_id,
                        "dlc": msg.dlc,
                        "data": bytes(msg.data).hex(),
                        "direction": direction,
                        "bus_time": bus_time,
                    },
                )
