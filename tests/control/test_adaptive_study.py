"""adaptive_study's selection of the robust study's categories, and its usage errors (one line, exit 2)."""

from __future__ import annotations

import pytest

from acrobot_hil.control.adaptive_study import FINE, category_levels, main
from acrobot_hil.robustness.study import FINE_MISMATCH, default_levels


def test_fine_is_the_four_fine_categories_and_the_nominal_row() -> None:
    levels = category_levels(["fine"], 150.0)
    assert levels[0].category == "nominal"
    assert [lv.category for lv in levels[1:]] == [c for c in FINE for _ in FINE_MISMATCH]
    assert [lv.value for lv in levels[1:9]] == list(FINE_MISMATCH)
    # The levels are the study's own (the same objects' values, in its order), not a copy that could drift.
    every = {(lv.category, lv.value): lv for lv in default_levels(150.0)}
    assert all(every[(lv.category, lv.value)] == lv for lv in levels)


def test_named_categories_keep_the_study_order() -> None:
    levels = category_levels(["Coulomb friction", "velocity noise"], 150.0)
    cats = [lv.category for lv in levels]
    assert cats == ["nominal"] + ["Coulomb friction"] * 4 + ["velocity noise"] * 5


def test_unknown_category_names_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown category 'bogus'; valid: fine, 'nominal'"):
        category_levels(["bogus"], 150.0)


@pytest.mark.parametrize(
    "args",
    [
        ["--category", "bogus"],
        ["--seed", "-1", "--category", "fine"],
        ["--controller", "lqr"],
        ["--velocity-noise", "nan"],
        ["--coulomb", "inf"],
        ["--factor", "nan"],
    ],
)
def test_bad_arguments_are_one_line_errors(args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(args) == 2
    out = capsys.readouterr()
    assert out.out == ""
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
