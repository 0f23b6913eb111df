"""`benchmarks/ceiling.py`: the `all` row pools a variant's per-task differences to the baseline, and only for a
variant that ran every task the baseline ran."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def row(variant, task, success):
    return {"variant": variant, "task": task, "seeds": list(range(len(success))), "scenes": [200],
            "budget_episodes": 4000, "changed": {}, "success": success}


def test_the_all_row_is_the_mean_over_tasks_of_the_differences(monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))  # a script, imported as it imports its directory
    from ceiling import pooled

    base = {"left": [0.70, 0.80, 0.75], "right": [0.90, 0.92, 0.94]}
    better = {"left": [0.80, 0.90, 0.85], "right": [0.93, 0.95, 0.97]}
    rows = [row("default", t, s) for t, s in base.items()] + [row("better", t, s) for t, s in better.items()]
    rows.append(row("left_only", "left", [0.9, 0.9]))
    (all_row,) = pooled(rows, "default")  # neither the baseline nor the variant missing a task gets one
    assert all_row["variant"] == "better" and all_row["tasks"] == ["left", "right"]
    assert all_row["diff"] == pytest.approx(((0.85 - 0.75) + (0.95 - 0.92)) / 2)
    assert all_row["mean"] == pytest.approx((0.85 + 0.95) / 2)
    assert all_row["diff_low"] <= all_row["diff"] <= all_row["diff_high"]
    assert all_row["seeds"] == [[0, 1, 2], [0, 1, 2]] and len(all_row["success"]) == 6
