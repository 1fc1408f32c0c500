"""The bench scripts' own logic, in process: like-for-like baselines, lost slots, floor ratios, rendering."""

from __future__ import annotations

import math

import numpy as np
import pytest
from bench_support import load

from acrobot_hil.config.models import AcrobotConfig, ControllerConfig, KapitzaGains, PlantParams, PostureLoop
from acrobot_hil.control import KapitzaController, KapitzaLiteralController
from acrobot_hil.dynamics import JointState
from acrobot_hil.runtime.stats import CycleStats

bench_control = load("bench_control")
bench_loop = load("bench_loop")
run_all = load("run_all")

DISTRIBUTED = PlantParams(com_p=0.42, com_a=0.31, inertia_p=0.35, inertia_a=0.12, rotor_inertia=2e-4, gear_ratio=30.0)
ALL_OPTIONS = KapitzaGains(
    inertia="unit",
    gravity_term="torque",
    coriolis_term="physical",
    centripetal_sign="physical",
    virtual_force="full",
    posture=PostureLoop(k_a=-0.05, d_a=-0.03, k_p=0.02, d_p=0.01),
)


@pytest.mark.parametrize("plant", [PlantParams(), DISTRIBUTED])
@pytest.mark.parametrize("gains", [KapitzaGains(), ALL_OPTIONS])
def test_term_by_term_baseline_is_the_same_law(plant: PlantParams, gains: KapitzaGains) -> None:
    cfg = AcrobotConfig(plant=plant, controller=ControllerConfig(kapitza=gains))
    rng = np.random.default_rng(7)
    for ctrl in (KapitzaController(cfg), KapitzaLiteralController(cfg)):
        for _ in range(200):
            s = JointState(*(float(v) for v in rng.uniform([-1, -2, -3, -3], [1, 2, 3, 3])))
            fast = ctrl.torque(s, 0.0)
            slow = bench_control.kapitza_terms_math(ctrl.law, *s)
            assert slow == pytest.approx(fast, rel=1e-9, abs=1e-9)


def test_summarise_leaves_lost_slots_out_of_latency_but_counts_them() -> None:
    jitter = np.array([10e-6, 3.5e-3, 2.5e-3, 20e-6])  # a stall: two lost slots with their true lateness
    latency = np.array([100e-6, math.nan, math.nan, 300e-6])
    miss = np.array([False, True, True, False])
    out = bench_loop.summarise(jitter, latency, miss, np.array([50e-6, math.nan, math.nan, 70e-6]))
    assert out["misses"] == 2 and out["lost"] == 2 and out["cycles"] == 4
    assert out["latency_max_us"] == pytest.approx(300.0)
    assert out["latency_p50_us"] == pytest.approx(200.0)  # over the two real samples only
    assert out["jitter_max_us"] == pytest.approx(3500.0)  # the stall's length is not capped


@pytest.mark.parametrize("lost_latency", ["record_lost", "zero"])
def test_run_phase_slots_counts_the_lost_slots_inside_the_balance_phase(lost_latency: str) -> None:
    st = CycleStats(32)
    for _ in range(3):
        st.record(10_000, 200_000, False)
    # Two lost slots (a stall of 2.5 periods), then the balance phase goes on.
    if lost_latency == "record_lost":
        st.record_lost(2_500_000, 2, 1_000_000)
    else:
        for lateness in (2_500_000, 1_500_000):
            st.record(lateness, 0, True)  # how the loop recorded lost slots before record_lost
    for _ in range(2):
        st.record(10_000, 200_000, False)
    for _ in range(4):  # the stop phase
        st.record(10_000, 150_000, False)
    assert bench_loop.run_phase_slots(st, 5) == 7
    assert bench_loop.run_phase_slots(st, 3) == 3
    assert bench_loop.run_phase_slots(st, 0) == 0
    assert bench_loop.run_phase_slots(st, 99) == st.n


def test_floor_multiples_are_none_where_the_floor_is_zero() -> None:
    loop = {"misses": 4.0, "jitter_p99_us": 300.0, "latency_p99_us": 600.0}
    v = bench_loop.vs_floor(loop, {"misses": 2.0, "lateness_p99_us": 150.0})
    assert v == {"misses_x_floor": 2.0, "lateness_p99_x_floor": 2.0, "latency_p99_x_floor": 4.0}
    v0 = bench_loop.vs_floor(loop, {"misses": 0.0, "lateness_p99_us": math.nan})
    assert v0 == {"misses_x_floor": None, "lateness_p99_x_floor": None, "latency_p99_x_floor": None}


def test_median_over_repeats_skips_non_finite_values() -> None:
    runs = [{"a": 1.0, "b": math.nan}, {"a": 3.0, "b": math.nan}, {"a": 2.0, "b": 5.0}]
    assert bench_loop.median_of(runs) == {"a": 2.0, "b": 5.0}


@pytest.mark.parametrize("text", ["nan", "0", "1e9", "abc", "500,"])
def test_bad_rates_are_refused(text: str) -> None:
    with pytest.raises(ValueError, match="--rates"):
        bench_loop.parse_rates(text)


def test_loop_rows_set_each_loop_beside_the_baseline_and_the_floor() -> None:
    side = {f"{k}_{s}_us": 100.0 for k in ("jitter", "latency", "host") for s in ("p50", "p99", "max")}
    result = {
        "rates": {
            "1000": {
                "ours": {**side, "misses": 3.0},
                "baseline": {**side, "jitter_p99_us": 400.0, "misses": 6.0},
                "floor": {"lateness_p99_us": 50.0, "misses": 0.0},
            }
        }
    }
    rows = {(r["metric"], r["baseline"].split(" ")[0]): r for r in bench_loop.table_rows(result)}
    assert rows[("1000 Hz loop, wake-up lateness p99", "canopen")]["ratio"] == pytest.approx(4.0)
    assert rows[("1000 Hz loop, deadline misses", "canopen")]["ratio"] == pytest.approx(2.0)
    assert rows[("1000 Hz loop (ours), wake-up lateness p99", "host")]["ratio"] == pytest.approx(0.5)
    assert rows[("1000 Hz loop (ours), deadline misses", "host")]["ratio"] == 0.0
    md = run_all._explicit(bench_loop.table_rows(result))
    assert all("None" not in cell for row in md for cell in row)


def test_quick_report_is_labelled_and_never_lands_on_the_real_results() -> None:
    report = {
        "started_utc": "2026-12-17 00:00 UTC",
        "machine": {"cpu": "x", "cores": 2, "os": "Linux", "python": "3.11", "numpy": "2"},
        "load_before": (0.0, 0.0, 0.0),
        "load_after": (0.0, 0.0, 0.0),
        "quick": True,
        "benches": {},
    }
    assert run_all.markdown(report).startswith("**QUICK SMOKE RUN")
    assert not run_all.markdown({**report, "quick": False}).startswith("**QUICK")
    assert run_all._fmt(None) == "n/a"
