"""Energy drift of the scalar RK4 over 10 s without torque or friction: the Physics figures of docs/design.md.

    .venv/bin/python bench/evidence/energy_drift.py            # about 10 s

The set-up of ``tests/dynamics/test_dynamics_physics.py::test_energy_conserved_without_torque_or_friction``
(which asserts < 1e-8): start (1.0, −0.6, 1.5, −2.0), RK4 at 0.1 ms for 10 s, τ = 0; the drift is
the largest |E(t) − E(0)| seen every 10 ms, relative to the largest potential swing plus the
initial kinetic energy (E itself may be near 0). Prints it for the point-mass (section IV) and the
distributed-inertia plant of that test.
"""

from __future__ import annotations

from acrobot_hil.config.models import PlantParams
from acrobot_hil.dynamics import AcrobotModel, JointState, rk4_step
from acrobot_hil.dynamics.model import total_energy

VARIANTS = {
    "point_mass": PlantParams(),
    "distributed": PlantParams(
        com_p=0.42, com_a=0.31, inertia_p=0.35, inertia_a=0.12, rotor_inertia=2.0e-4, gear_ratio=30.0
    ),
}


def relative_drift(p: PlantParams, dt: float = 1e-4, steps: int = 100_000) -> float:
    m = AcrobotModel.from_params(p)
    s = JointState(1.0, -0.6, 1.5, -2.0)
    e0 = total_energy(m, *s)
    scale = 2.0 * (m.grav_p + m.grav_a) + abs(e0)
    worst = 0.0
    for k in range(steps):
        s = rk4_step(m, s, 0.0, dt)
        if k % 100 == 99:
            worst = max(worst, abs(total_energy(m, *s) - e0))
    return float(worst / scale)


def main() -> int:
    for name, p in VARIANTS.items():
        print(f"{name}: relative energy drift over 10 s at 0.1 ms: {relative_drift(p):.2g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
