"""count_kinds: the one tally of safety events by kind (the run summary's "safety events" row)."""

from __future__ import annotations

from acrobot_hil.safety.events import SafetyEvent, SafetyLog, count_kinds


def test_counts_each_kind_in_order_of_first_appearance() -> None:
    log = SafetyLog()
    for kind, cycle in (("torque_clamp", 3), ("tpdo_late", 4), ("torque_clamp", 5), ("torque_off", 9)):
        log.add(SafetyEvent(kind, "test", cycle))
    counts = count_kinds(log.events)
    assert counts == {"torque_clamp": 2, "tpdo_late": 1, "torque_off": 1}
    assert list(counts) == ["torque_clamp", "tpdo_late", "torque_off"]
    assert count_kinds([]) == {}
