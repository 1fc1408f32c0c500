"""Robustness table (markdown) and plot (success vs level, one panel per category)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from acrobot_hil.robustness.study import Level, StudyResult


def markdown_table(results: Sequence[StudyResult]) -> str:
    """Category scores (each over its levels and the shared nominal row), then the per-level table."""
    return category_table(results) + "\n" + level_table(results)


def level_label(lv: Level) -> str:
    """A level's value as the tables print it: its note with the value, or the value with its unit."""
    unit = f" {lv.unit}" if lv.unit else ""
    return f"{lv.note} ({lv.value:.3g}{unit})" if lv.note else f"{lv.value:g}{unit}"


def level_table(results: Sequence[StudyResult]) -> str:
    """Success fraction of every level, one column per controller (the levels are the same for all)."""
    head = "| category | level | " + " | ".join(r.controller for r in results) + " |\n"
    head += "|---|---:|" + "---:|" * len(results) + "\n"
    rows = []
    for k, lv in enumerate(results[0].levels):
        name = level_label(lv)
        cells = " | ".join(f"{float(np.mean(r.success[k])):.2f}" for r in results)
        rows.append(f"| {lv.category} | {name} | {cells} |\n")
    return head + "".join(rows)


def category_table(results: Sequence[StudyResult]) -> str:
    cats = list(results[0].category_scores())
    head = "| category | " + " | ".join(r.controller for r in results) + " |\n"
    head += "|---|" + "---:|" * len(results) + "\n"
    scores = [r.category_scores() for r in results]
    rows = [f"| {c} | " + " | ".join(f"{s[c]:.2f}" for s in scores) + " |\n" for c in cats]
    overall = "| **mean** | " + " | ".join(f"{np.mean([s[c] for c in cats if c != 'nominal']):.2f}" for s in scores)
    return head + "".join(rows) + overall + " |\n"


def plot_study(results: Sequence[StudyResult], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cats = [c for c in results[0].category_scores() if c != "nominal"]
    cols = 4
    rows = (len(cats) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), dpi=100, squeeze=False)
    for ax, cat in zip(axes.ravel(), cats, strict=False):
        for r in results:
            picked = [k for k, level in enumerate(r.levels) if level.category == cat]
            xs = [_nominal_value(r, cat)] + [r.levels[k].value for k in picked]
            ys = [float(np.mean(r.success[k])) for k in [0, *picked]]
            order = np.argsort(xs)
            ax.plot(np.array(xs)[order], np.array(ys)[order], marker="o", label=r.controller)
        unit = next(lv.unit for lv in results[0].levels if lv.category == cat)
        ax.set_title(f"{cat} ({unit})" if unit else cat, fontsize=8)
        ax.set_ylim(-0.05, 1.05)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(cats) :]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("success fraction vs level (seeded starts, converged at the end)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _nominal_value(r: StudyResult, cat: str) -> float:
    """Where the nominal run sits on a category's axis."""
    if cat == "torque limit":
        return r.torque_limit
    if cat == "control rate":
        return r.control_rate
    unit = next((lv.unit for lv in r.levels if lv.category == cat), "")
    return 1.0 if "×" in unit else 0.0
