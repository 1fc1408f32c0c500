"""A safe excitation for identification: a seeded multisine on the elbow, with the Acrobot hanging down.

It is an ordinary controller (state in, torque out), so the same object drives the offline simulator and the
bus. Around the hanging equilibrium the plant is stable, so an open-loop multisine is safe as long as the
elbow stays inside its envelope; a soft spring on θ_a keeps it centred and pushes back near the envelope's edge,
and the total torque is bounded by construction (|τ| ≤ amplitude + spring limit). The spring makes the
experiment closed loop, which least squares tolerates: the regression uses the torque that was applied, and the
sensor noise (quantisation) is independent of it.

Schroeder phases keep the crest factor low, so a given peak torque carries the most excitation power.
"""

from __future__ import annotations

import math

import numpy as np

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.config.sysid import ExcitationSettings
from acrobot_hil.control.batch import BatchController
from acrobot_hil.dynamics.angles import wrap_angle_array, wrap_angle_exact
from acrobot_hil.dynamics.state import JointState


class MultisineExcitation(BatchController):
    """τ_a = ramp(t) · Σ A cos(2π f_k t + φ_k) − spring(θ_a), bounded."""

    name = "sysid"

    def __init__(self, s: ExcitationSettings | AcrobotConfig) -> None:
        if isinstance(s, AcrobotConfig):  # built by the controller registry from a whole config
            s = s.controller.sysid
        self.settings = s
        self.freqs = np.geomspace(s.f_min, s.f_max, s.n_tones)
        k = np.arange(1, s.n_tones + 1)
        # Schroeder phases, then a seeded shuffle of their order: different seeds, different (equally good) signals.
        phases = -np.pi * k * (k - 1) / s.n_tones
        np.random.default_rng(s.seed).shuffle(phases)
        self.phases = phases
        # Scale so the peak over a long grid is the configured amplitude.
        grid = np.linspace(0.0, 1.0 / s.f_min * 4.0, 20000)
        raw = np.cos(2.0 * np.pi * self.freqs[None, :] * grid[:, None] + self.phases[None, :]).sum(axis=1)
        self._scale = s.amplitude / float(np.max(np.abs(raw)))
        self._two_pi_f = tuple(float(v) for v in 2.0 * np.pi * self.freqs)
        self._phi = tuple(float(v) for v in self.phases)
        self._bound = s.amplitude + s.spring * s.envelope_theta_a + s.damping * 10.0

    def signal(self, t: float) -> float:
        ramp = 1.0 if self.settings.ramp == 0.0 else min(1.0, t / self.settings.ramp)
        total = 0.0
        for w, p in zip(self._two_pi_f, self._phi, strict=True):
            total += math.cos(w * t + p)
        return ramp * self._scale * total

    def torque(self, state: JointState, t: float) -> float:
        s = self.settings
        theta_a = wrap_angle_exact(float(state.theta_a))
        # The spring stiffens past the envelope: the elbow is pushed back before the host envelope would trip.
        over = max(0.0, abs(theta_a) - s.envelope_theta_a)
        spring = -(s.spring * theta_a + s.spring * 10.0 * math.copysign(over, theta_a)) - s.damping * state.omega_a
        tau = self.signal(t) + spring
        return float(max(-self._bound, min(self._bound, tau)))

    def torque_batch(self, state: JointState, t: float) -> np.ndarray:
        s = self.settings
        ta = wrap_angle_array(state.theta_a)
        over = np.maximum(0.0, np.abs(ta) - s.envelope_theta_a)
        spring = -(s.spring * ta + s.spring * 10.0 * np.copysign(over, ta)) - s.damping * np.asarray(state.omega_a)
        return np.asarray(np.clip(self.signal(t) + spring, -self._bound, self._bound), dtype=float)


__all__ = ["ExcitationSettings", "MultisineExcitation"]
