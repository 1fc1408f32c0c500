"""Nonlinear MPC: recovers the Fig. 4 push the linear laws lose, batch = scalar, background solves, config."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from acrobot_hil.config import ConfigError, load_config
from acrobot_hil.config.models import AcrobotConfig, InitialState
from acrobot_hil.config.mpc import MpcSettings, resolve_solve
from acrobot_hil.control import make_controller
from acrobot_hil.control.mpc import MpcController
from acrobot_hil.control.mpc_problem import MpcProblem
from acrobot_hil.dynamics import AcrobotModel, JointState, accelerations, mass_matrix, rk4_step
from acrobot_hil.sim import simulate
from acrobot_hil.sim.paper import FIG4_FORCE

REPO = Path(__file__).resolve().parents[2]
PAPER = load_config(REPO / "configs" / "paper.yaml")
LIMIT = 150.0  # N·m: the bound under which the linear controllers lose the Fig. 4 push


def _cfg(kind: str = "mpc", solve: str = "inline", **sim: object) -> AcrobotConfig:
    """configs/paper.yaml, Fig. 4 case: upright start, 5 N at the tip for 3 s, |τ_a| ≤ 150 N·m, on the PERFECT
    twin (the model itself, exact sensing): what these tests pin is the controller's own arithmetic and the
    result as it stood before issue 12, with the MPC's own observer (no estimator stage). The realistic twin and
    the estimator: tests/control/test_mpc_rig.py."""
    data = PAPER.model_dump()
    data["limits"]["torque"] = LIMIT
    data["controller"]["kind"] = kind
    data["controller"]["mpc"]["solve"] = solve
    data["emulator"]["twin"]["kind"] = "perfect"
    data["estimator"]["kind"] = "none"
    data["sim"].update({"initial": InitialState().model_dump(), "disturbances": [FIG4_FORCE.model_dump()], **sim})
    return AcrobotConfig.model_validate(data)


def _mpc(cfg: AcrobotConfig) -> MpcController:
    ctl = make_controller("mpc", cfg)
    assert isinstance(ctl, MpcController)
    return ctl


# -- the point of the controller ------------------------------------------------------------------


def test_fig4_push_mpc_recovers_where_the_linear_laws_do_not() -> None:
    cfg = _cfg()
    ctl = _mpc(cfg)
    res = simulate(cfg, ctl)
    a = res.arrays()
    assert res.converged and not res.diverged
    assert res.settling_time is not None and res.settling_time < 8.0  # measured 5.15 s
    # The plan's own bound, on what the controller returned (tau_raw), before the simulator's clamp
    # to limits.torque: a clamped value would pass this whatever the optimiser did.
    raw = np.abs([s.tau_raw for s in res.samples])
    assert float(raw.max()) <= LIMIT + 1e-9
    assert float(raw.max()) > 0.9 * LIMIT  # it needed (nearly) all of the bound (measured: all of it)
    # The recovery swings the elbow far outside the upright linearisation: why a linear law cannot do it.
    assert float(np.abs(a["theta_a"]).max()) > 1.0  # measured 2.08 rad
    assert ctl.stats.solves == round(cfg.sim.duration / cfg.controller.mpc.step)
    assert ctl.stats.failed == 0
    for kind in ("lqr", "lqr-integral"):
        lin = simulate(_cfg(kind), make_controller(kind, _cfg(kind)))
        assert not lin.converged, kind
        assert lin.diverged, kind  # not merely slow: it falls and spins


def test_deterministic_inline_and_reset_between_runs() -> None:
    cfg = _cfg(duration=1.5, step=5e-4)
    ctl = _mpc(cfg)
    first = simulate(cfg, ctl)  # simulate() calls reset() before it starts
    stats = (ctl.stats.solves, ctl.stats.failed)
    second = simulate(cfg, ctl)
    fresh = simulate(cfg, _mpc(cfg))
    for other in (second, fresh):
        for key, col in first.arrays().items():
            np.testing.assert_array_equal(other.arrays()[key], col, err_msg=key)
    assert (ctl.stats.solves, ctl.stats.failed) == stats == (30, 0)
    assert ctl.last_disturbance[0] < -1.0  # the observer saw the push (≈ −6.2 N·m on θ_p) in both runs


def _bounded(limit: float, **mpc: object) -> AcrobotConfig:
    data = PAPER.model_dump()
    data["estimator"]["kind"] = "none"  # the MPC itself, not behind the stage
    data["limits"]["torque"] = limit
    data["controller"]["kind"] = "mpc"
    data["controller"]["mpc"].update({"solve": "inline", **mpc})
    return AcrobotConfig.model_validate(data)


def _raw_torques(ctl: MpcController, x0: JointState, seconds: float) -> np.ndarray:
    """What the controller itself returns at 1 kHz around the plant, with no clamp anywhere."""
    model = AcrobotModel.from_params(PAPER.plant)
    x, out = x0, []
    for k in range(round(seconds / 1e-3)):
        tau = ctl.torque(x, k * 1e-3)
        out.append(tau)
        x = rk4_step(model, rk4_step(model, x, tau, 5e-4), tau, 5e-4)
    return np.abs(out)


@pytest.mark.parametrize(
    ("limit", "configured", "bound"),
    [(80.0, None, 80.0), (80.0, 50.0, 50.0), (80.0, 200.0, 80.0)],
    ids=["default-is-limits", "configured-lower", "never-above-limits"],
)
def test_the_plan_is_bounded_by_limits_torque_unless_configured_lower(
    limit: float, configured: float | None, bound: float
) -> None:
    cfg = _bounded(limit, torque_limit=configured)
    ctl = _mpc(cfg)
    assert ctl.torque_limit == ctl.problem.torque_limit == bound
    # 0.3 rad of lean at rest needs more than 80 N·m to bring back: the plan saturates.
    raw = _raw_torques(ctl, JointState(0.3, 0.0, 0.0, 0.0), 0.5)  # saturates from 0.2 s on (measured)
    assert float(raw.max()) <= bound + 1e-9
    assert float(raw.max()) >= 0.999 * bound


def test_a_bound_below_limits_is_announced() -> None:
    from acrobot_hil.control.torque_bound import sweep_bound_note, torque_bound_note

    assert torque_bound_note(_bounded(500.0)) is None  # the default: the plan bound is limits.torque
    assert torque_bound_note(_bounded(100.0, torque_limit=300.0)) is None  # capped at limits.torque
    assert torque_bound_note(_bounded(500.0, torque_limit=150.0)) == (
        "note: mpc plans with |τ_a| <= 150 N·m (controller.mpc.torque_limit), below limits.torque = 500 N·m"
    )
    # `roa`/`robust --torque-limit 150` on a 500 N·m config: the MPC would plan past the sweep's clamp.
    assert sweep_bound_note(_bounded(500.0), "mpc", 150.0) == (
        "note: mpc designs with |τ_a| <= 500 N·m (controller.mpc.torque_limit / limits.torque), "
        "the sweep clamps at 150 N·m"
    )
    assert sweep_bound_note(_bounded(150.0), "mpc", 150.0) is None  # configs/evidence-150.yaml
    assert sweep_bound_note(_bounded(500.0), "lqr", 150.0) is None  # no bound of its own


def test_sim_says_so_where_the_run_starts(tmp_path: Path) -> None:
    import subprocess
    import sys

    cfg = tmp_path / "mpc150.yaml"
    cfg.write_text("controller:\n  kind: mpc\n  mpc: {torque_limit: 150.0}\nsim: {duration: 0.05}\n")
    res = subprocess.run(
        [sys.executable, "-m", "acrobot_hil.cli", "sim", "--config", str(cfg), "--out", str(tmp_path / "x.mcap")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    assert res.returncode == 0, res.stderr
    note = "note: mpc plans with |τ_a| <= 150 N·m (controller.mpc.torque_limit), below limits.torque = 500 N·m"
    assert note in res.stderr.splitlines(), res.stderr


# -- batch and scalar interfaces ------------------------------------------------------------------


@pytest.mark.parametrize("tracking", [False, True], ids=["plan-only", "tracking"])
def test_torque_batch_equals_torque_and_non_finite_rows_give_zero(tracking: bool) -> None:
    data = _cfg().model_dump()
    data["controller"]["mpc"]["tracking"] = tracking  # the tracking loop too: per case, bit for bit
    cfg = AcrobotConfig.model_validate(data)
    model = AcrobotModel.from_params(cfg.plant)
    single, batch = _mpc(cfg), _mpc(cfg)
    n_same = 3
    x = JointState(0.05, -0.1, 0.0, 0.0)
    period, fx = 1e-3, FIG4_FORCE.fx
    for k in range(400):  # 0.4 s: eight re-plans under the push
        t = k * period
        tau = single.torque(x, t)
        rows = [[*x]] * n_same + [[math.nan, 0.0, 0.0, 0.0], [0.0, math.inf, 0.0, 0.0]]
        with np.errstate(invalid="ignore"):  # wrapping inf is NaN, which is the point of the row
            u = batch.torque_batch(JointState(*np.array(rows).T), t)
        assert u.shape == (n_same + 2,)
        assert u[:n_same].tolist() == [tau] * n_same  # bit for bit
        assert u[n_same:].tolist() == [0.0, 0.0]
        x = rk4_step(model, rk4_step(model, x, tau, period / 2, fx), tau, period / 2, fx)
    assert single.stats.solves == 8 and single.stats.failed == 0
    assert batch.stats.solves == n_same * 8  # one solve per finite case and re-plan, none for the bad rows
    assert abs(tau) > 1.0  # the comparison covered a non-trivial plan


# -- background solves ----------------------------------------------------------------------------


def _mpc_threads() -> set[threading.Thread]:
    return {th for th in threading.enumerate() if th.name.startswith("mpc")}


# Wall-clock seconds per plant second in the real-clock test. 1 would be the bus's pace; a shared 2-core CI
# host at load ~10 then delivers plans a whole re-plan interval late and the plant falls (measured, with the
# code before and after issue 12 alike). At 4 the solves still land at whatever cycle they finish, which is
# what the test is about, with room for a loaded host.
_SLOWDOWN = 4.0


def _loop(ctl: MpcController, model: AcrobotModel, duration: float, wall_clock: bool) -> list[JointState]:
    """A 1 kHz loop around the plant. On the wall clock each tick waits for its deadline (``_SLOWDOWN`` × the
    period), so background solves land at whatever cycle they finish, as on the bus; otherwise flat out."""
    x = JointState(0.02, 0.0, 0.0, 0.0)
    period = 1e-3
    out = [x]
    start = time.perf_counter()
    for k in range(round(duration / period)):
        tau = ctl.torque(x, k * period)
        x = rk4_step(model, rk4_step(model, x, tau, period / 2), tau, period / 2)
        out.append(x)
        wait = start + (k + 1) * period * _SLOWDOWN - time.perf_counter()
        if wall_clock and wait > 0:
            time.sleep(wait)
    return out


def test_background_solves_are_adopted_and_balance_a_perturbation_on_a_real_clock() -> None:
    cfg = _cfg(solve="background", disturbances=[])
    model = AcrobotModel.from_params(cfg.plant)
    ref = _loop(_mpc(_cfg(solve="inline", disturbances=[])), model, 2.0, wall_clock=False)
    before = _mpc_threads()
    ctl = _mpc(cfg)
    assert ctl.stats.background
    run = _loop(ctl, model, 2.0, wall_clock=True)
    assert _mpc_threads() - before  # the worker thread exists
    assert ctl.stats.solves >= 10  # of 40 re-plan instants: a shared machine may skip some, never most
    assert ctl.stats.solves + ctl.stats.skipped <= 40 and ctl.stats.failed == 0
    # Balanced as the inline controller balances: the same swing (the plan answers 0.02 rad of lean with
    # a 0.79 rad elbow swing, measured), back near upright after 2 s. Its plans start a few cycles late
    # here, and later still on a loaded host, so not bit for bit and not at the same place: inline ends
    # at |θ| 0.019 rad, |ω| 0.053 rad/s; background runs on a 2-core host at load 8-10 ended at up to
    # 0.052 rad and 0.19 rad/s. The bounds below leave room for that; a fallen Acrobot is radians away.
    swing = np.abs(np.array(run)).max(axis=0)
    ref_swing = np.abs(np.array(ref)).max(axis=0)
    assert np.all(swing[:2] <= 1.25 * ref_swing[:2]), (swing, ref_swing)
    assert max(abs(run[-1].theta_p), abs(run[-1].theta_a)) < 0.15, run[-1]  # back near upright
    assert max(abs(run[-1].omega_p), abs(run[-1].omega_a)) < 0.6, run[-1]  # and settling
    ctl.close()
    assert not (_mpc_threads() - before)  # close() joined the worker
    # Still usable after close(), now solving inline: the solve happens inside the call.
    ctl.reset()
    assert not ctl.stats.background
    ctl.torque(run[-1], 0.0)
    assert ctl.stats.solves == 1


# -- the equilibrium the plan aims for ------------------------------------------------------------


@pytest.fixture(scope="module")
def problem() -> MpcProblem:
    return MpcProblem(AcrobotModel.from_params(PAPER.plant), MpcSettings(), LIMIT)


def _residual(m: AcrobotModel, x: np.ndarray, u: float, d: tuple[float, float]) -> np.ndarray:
    """M q̈ − d at rest, q̈ from the model's own accelerations under τ_a = u; zero at an equilibrium."""
    ap, aa = accelerations(m, x[0], x[1], x[2], x[3], u)
    mm = mass_matrix(m, x[1])
    return np.array([mm.m_pp * ap + mm.m_pa * aa + d[0], mm.m_pa * ap + mm.m_aa * aa + d[1]])


@pytest.mark.parametrize("d", [(-6.25, -2.5), (3.0, 1.0), (0.0, 0.0), (-20.0, 4.0)])
def test_equilibrium_holds_the_disturbance(problem: MpcProblem, d: tuple[float, float]) -> None:
    x, u = problem.equilibrium(d[0], d[1], max_lean=0.5)
    assert x[1] == 0.0 and x[2] == 0.0 and x[3] == 0.0
    assert abs(x[0]) < 0.5
    np.testing.assert_allclose(_residual(problem.model, x, u, d), 0.0, atol=1e-9)
    # Gravity holds the push: a generalised force towards −θ_p (d_p < 0) is met by leaning towards +θ_p.
    assert np.sign(x[0]) == -np.sign(d[0])


def test_equilibrium_lean_is_clamped_to_max_lean(problem: MpcProblem) -> None:
    m = problem.model
    d = (-(m.grav_p + m.grav_a) * 0.9, 2.0)  # needs asin(0.9) ≈ 1.12 rad of lean
    x, u = problem.equilibrium(d[0], d[1], max_lean=0.3)
    assert x[0] == pytest.approx(0.3, abs=1e-12)
    res = _residual(m, x, u, d)
    assert abs(res[1]) < 1e-9  # the elbow torque still holds the elbow at the clamped lean
    assert abs(res[0]) > 1.0  # but the base cannot be held there: the clamp bounds the aim, not physics
    x_neg, _ = problem.equilibrium(-d[0], d[1], max_lean=0.3)
    assert x_neg[0] == pytest.approx(-0.3, abs=1e-12)


# -- config ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ("horizon_steps: 0", "controller.mpc.horizon_steps: Input should be greater than or equal to 1"),
        ("horizon_steps: 100000", "controller.mpc.horizon_steps: Input should be less than or equal to 1000"),
        ("torque_limit: .inf", "controller.mpc.torque_limit: Input should be a finite number"),
        ("step: -0.05", "controller.mpc.step: Input should be greater than 0"),
        ("q: [1.0, 1.0, 1.0]", "controller.mpc.q"),
        ("q: [1.0, -1.0, 1.0, 1.0]", "controller.mpc.q.1: Input should be greater than or equal to 0"),
        ("r: 0", "controller.mpc.r: Input should be greater than 0"),
        ("max_lean: 2.0", "controller.mpc.max_lean: Input should be less than"),
        ("solve: threaded", "controller.mpc.solve: Input should be 'auto', 'inline' or 'background'"),
        ("background: true", "controller.mpc.background: unknown key"),
    ],
)
def test_bad_mpc_settings_give_a_one_line_config_error(tmp_path: Path, body: str, expected: str) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(f"controller:\n  kind: mpc\n  mpc:\n    {body}\n")
    with pytest.raises(ConfigError) as info:
        load_config(f)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1, msg
    assert msg.startswith(f"{f}: ") and expected in msg, msg


def test_solve_auto_resolves_by_pacing() -> None:
    auto = MpcSettings()
    assert auto.solve == "auto"
    assert resolve_solve(auto, wall_clock=True).solve == "background"
    assert resolve_solve(auto, wall_clock=False).solve == "inline"
    for fixed in ("inline", "background"):
        s = MpcSettings(solve=fixed)
        assert resolve_solve(s, wall_clock=True) is s and resolve_solve(s, wall_clock=False) is s
    assert not _mpc(_cfg(solve="auto")).stats.background  # outside the service, auto is inline


def test_casadi_loads_only_when_an_mpc_is_built() -> None:
    # Every other controller, the service and the vcan VM (slow imports over 9p) never pay for CasADi.
    import subprocess
    import sys

    probe = (
        "import sys\n"
        "import acrobot_hil.control, acrobot_hil.runtime.service\n"
        "before = 'casadi' in sys.modules\n"
        "from acrobot_hil.config import AcrobotConfig\n"
        "acrobot_hil.control.make_controller('mpc', AcrobotConfig())\n"
        "print(before, 'casadi' in sys.modules)\n"
    )
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["False", "True"]


def test_gauss_newton_hessian_gives_the_exact_hessians_first_iterate() -> None:
    # One SQP iteration from zero multipliers: the Lagrangian's Hessian is the cost's, so the cheap
    # constant Gauss-Newton Hessian must give the same plan (to solver round-off).
    cfg = _cfg()
    m = AcrobotModel.from_params(cfg.plant)
    s = cfg.controller.mpc
    gn, exact = MpcProblem(m, s, LIMIT), MpcProblem(m, s, LIMIT, exact_hessian=True)
    for x0, d in ((np.array([0.05, -0.1, 0.0, 0.2]), (0.5, 0.1)), (np.array([-0.3, 1.2, 0.4, -2.0]), (-3.0, 0.0))):
        a, b = gn.solve(x0, d, s.max_lean, None), exact.solve(x0, d, s.max_lean, None)
        assert a.ok and b.ok
        assert np.abs(a.inputs - b.inputs).max() <= 1e-6 * LIMIT
        assert np.abs(a.states - b.states).max() <= 1e-8
        assert np.abs(a.inputs).max() > 1.0  # a real plan, not a trivial zero
