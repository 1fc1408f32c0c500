"""Controller names: an alias builds the very law of its canonical name; unknown names are one-line errors;
the CoM-pendulum law's scalar constants are built by keyword, each from the quantity its name says."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from acrobot_hil.config.models import AcrobotConfig, ControllerConfig, Friction, PlantParams
from acrobot_hil.control import make_controller
from acrobot_hil.control.kapitza import KapitzaController, _Fast, _fast_constants
from acrobot_hil.control.kapitza_law import KapitzaLaw
from acrobot_hil.controller_names import ALIASES, CONTROLLER_NAMES, canonical_name
from acrobot_hil.dynamics import JointState

REPO = Path(__file__).resolve().parents[2]
CFG = AcrobotConfig()
STATES = np.random.default_rng(11).uniform(-0.2, 0.2, size=(32, 4))


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "acrobot_hil.cli", *args], capture_output=True, text=True, timeout=120, cwd=REPO
    )


# The contract, written out (not read from ALIASES, which is what is under test).
OLD_NAMES = (("kapitza", "com-pendulum"), ("kapitza-literal", "com-pendulum-literal"))


def test_the_aliases_are_the_old_names() -> None:
    assert dict(OLD_NAMES) == ALIASES


@pytest.mark.parametrize(("alias", "name"), OLD_NAMES)
def test_an_alias_builds_the_same_law_as_its_name(alias: str, name: str) -> None:
    old, new = make_controller(alias, CFG), make_controller(name, CFG)
    assert type(old) is type(new) and old.name == alias and new.name == name
    scalar = [[c.torque(JointState(*map(float, s)), 1e-3 * k) for k, s in enumerate(STATES)] for c in (old, new)]
    np.testing.assert_array_equal(scalar[0], scalar[1])
    old.reset(), new.reset()
    batch = [c.torque_batch(JointState(*STATES.T.copy()), 0.0) for c in (old, new)]
    np.testing.assert_array_equal(batch[0], batch[1])
    assert canonical_name(alias) == name and canonical_name(name) == name


def test_the_literal_and_the_posture_law_differ() -> None:
    # Guards the test above: a wrong alias target (kapitza -> com-pendulum-literal) gives other torques.
    a, b = make_controller("kapitza", CFG), make_controller("com-pendulum-literal", CFG)
    ta = [a.torque(JointState(*map(float, s)), 0.0) for s in STATES]
    tb = [b.torque(JointState(*map(float, s)), 0.0) for s in STATES]
    assert not np.array_equal(ta, tb)


def test_config_accepts_every_name_and_keeps_it_as_written() -> None:
    for name in ("com-pendulum", "kapitza", "com-pendulum-literal", "kapitza-literal"):
        assert ControllerConfig.model_validate({"kind": name}).kind == name


def test_an_unknown_name_is_a_one_line_error() -> None:
    with pytest.raises(ValueError) as err:
        make_controller("com-pendulm", CFG)
    msg = str(err.value)
    assert "\n" not in msg and "unknown controller 'com-pendulm'" in msg
    assert all(n in msg for n in CONTROLLER_NAMES)


def test_the_command_line_takes_the_new_name_and_refuses_a_wrong_one(tmp_path: Path) -> None:
    ok = _cli("sim", "--controller", "com-pendulum", "--duration", "0.2", "--out", str(tmp_path / "a.mcap"))
    assert ok.returncode == 0, ok.stderr
    assert "controller: com-pendulum" in ok.stdout
    bad = _cli("sim", "--controller", "kapitza-lit", "--duration", "0.2", "--out", str(tmp_path / "b.mcap"))
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "'kapitza-lit'" in lines[0]
    assert not (tmp_path / "b.mcap").exists()


def test_fast_constants_are_keyword_only_and_each_is_its_named_quantity() -> None:
    # Every parameter distinct (friction on, both joints different) so a swapped pair cannot agree by chance.
    plant = PlantParams(friction=Friction(viscous_p=0.11, viscous_a=0.23, coulomb_p=0.31, coulomb_a=0.47))
    ctrl = KapitzaController(CFG)
    law = KapitzaLaw.build(plant, ctrl.gains, literal=False)
    m, c = law.model, _fast_constants(law)
    ms = m.total_mass
    kp, ka = (m.m_p * m.lc_p + m.m_a * m.l_p) / ms, m.m_a * m.lc_a / ms
    expected = {
        "kp": kp, "ka": ka, "kpka": kp * ka,
        "a_pp": m.a_pp, "a_pa": m.a_pa, "a_aa": m.a_aa, "a_c": m.a_c, "grav_p": m.grav_p, "grav_a": m.grav_a,
        "vis_p": m.viscous_p, "vis_a": m.viscous_a, "cou_p": m.coulomb_p, "cou_a": m.coulomb_a,
        "cou_eps": m.coulomb_eps, "friction": m.has_friction, "ms": ms, "msg": ms * m.g,
        "kpt": law.k_p_theta, "kdt": law.k_d_theta, "kpr": law.k_p_r, "kdr": law.k_d_r,
        "th_des": law.theta_des, "r_des": law.r_des, "point_mass": law.point_mass_inertia,
        "grav_torque": law.gravity_torque, "cor": law.coriolis_factor, "cen": law.centripetal_sign,
        "full": law.full_virtual_force, "pka": law.posture_k_a, "pda": law.posture_d_a, "pkp": law.posture_k_p,
        "pdp": law.posture_d_p, "pki": law.posture_k_i, "plim": law.posture_limit,
        "posture": bool(law.posture_k_a or law.posture_d_a or law.posture_k_p or law.posture_d_p or law.posture_k_i),
    }  # fmt: skip
    assert {f.name for f in fields(_Fast)} == set(expected)
    assert {k: getattr(c, k) for k in expected} == expected
    assert m.viscous_p != m.viscous_a and m.coulomb_p != m.coulomb_a  # the swaps above are detectable
    with pytest.raises(TypeError):
        _Fast(*expected.values())  # type: ignore[misc]  # positional construction is refused
    assert c._replace(th_des=0.5).th_des == 0.5 and c.th_des == law.theta_des
