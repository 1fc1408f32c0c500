"""Tap that logs an offline simulation to MCAP through the shared Recorder."""

from __future__ import annotations

from acrobot_hil.config.emulator import true_plant
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.base import Controller
from acrobot_hil.dynamics import AcrobotModel, com_state
from acrobot_hil.estimation.report import estimate_messages, estimate_sources, has_estimates
from acrobot_hil.recorder import Recorder, topics
from acrobot_hil.sim.offline import Sample


class SimRecorderTap:
    """Logs every ``decimation``-th control tick: state, command, CoM, disturbance.

    ``TOPICS`` is what it writes: open the recorder with ``declare=SimRecorderTap.TOPICS`` so the log
    declares no channel that gets no message (there is no bus, drive or emulator in a simulation).
    """

    TOPICS = (topics.STATE, topics.COMMAND, topics.COM, topics.DISTURBANCE)

    @classmethod
    def topics_for(cls, controller: Controller) -> tuple[str, ...]:
        """``TOPICS``, plus /acrobot/estimate when the controller has an estimator stage or an observer."""
        return (*cls.TOPICS, topics.ESTIMATE) if has_estimates(controller) else cls.TOPICS

    def __init__(self, recorder: Recorder, cfg: AcrobotConfig) -> None:
        self._rec = recorder
        self._model = AcrobotModel.from_params(true_plant(cfg))  # the CoM of the TRUE state
        self._decimation = max(1, round(cfg.sim.control_rate / cfg.sim.log_rate))
        self._tick = 0

    def __call__(self, sample: Sample, controller: Controller) -> None:
        tick = self._tick
        self._tick += 1
        if tick % self._decimation:
            return
        t, s = sample.t, sample.measured
        rec = self._rec
        rec.log(
            topics.STATE, t, {"theta_p": s.theta_p, "theta_a": s.theta_a, "omega_p": s.omega_p, "omega_a": s.omega_a}
        )
        rec.log(topics.COMMAND, t, {"tau_a": sample.tau_a, "tau_raw": sample.tau_raw})
        c = com_state(self._model, *sample.true)
        # Only the CoM-pendulum laws have virtual inputs (eqs 27–28); for the others the keys are omitted.
        virtual = controller.telemetry()
        t_s, r_s = (virtual.T_s, virtual.R_s) if virtual is not None else (None, None)
        rec.log(
            topics.COM,
            t,
            {"theta_s": c.theta_s, "r_s": c.r_s, "omega_s": c.omega_s, "r_dot": c.r_dot, "T_s": t_s, "R_s": r_s},
        )
        rec.log(topics.DISTURBANCE, t, {"fx": sample.fx, "fy": sample.fy})
        for msg in estimate_messages(*estimate_sources(controller)):
            rec.log(topics.ESTIMATE, t, msg)
