"""`benchmarks/ceiling.py`: the `all` row pools a variant's per-task differences to the baseline, and only for a
variant that ran every task the baseline ran; `--compare` does the same for two recipes' evaluation tables, or for
a recipe's networks and the planner's scenes (`--planner`)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from trl_torchrl.report import stats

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


def test_compare_pools_two_recipes_networks_task_by_task(monkeypatch, tmp_path, bad_input):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    from ceiling import compare, network_success

    def table(name, cells):
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps([{"checkpoint": f"{name}/{t}{i}.pt", "task": t, "trained_on": t,
                                     "success_rate": s} for t, rates in cells.items() for i, s in enumerate(rates)]))
        return path

    new = table("new", {"left": [0.8, 0.9], "right": [0.95, 0.97]})
    old = table("old", {"left": [0.7, 0.8], "right": [0.94, 0.96], "straight": [0.5, 0.6]})
    compare(network_success([new, new]), network_success([old]), tmp_path / "out")  # a network given twice counts once
    result = json.loads((tmp_path / "out" / "compare.json").read_text())
    assert sorted(result["tasks"]) == ["left", "right"] and result["tasks"]["left"]["networks"] == 2
    assert result["tasks"]["left"]["diff"] == pytest.approx(0.1)
    old_left = result["tasks"]["left"]
    assert (old_left["baseline_iqm"], old_left["baseline_iqm_low"], old_left["baseline_iqm_high"]) == pytest.approx(
        stats.iqm_ci([[0.7, 0.8]]))  # the baseline's own IQM and interval, beside the recipe's
    assert result["all"]["diff"] == pytest.approx((0.1 + 0.01) / 2) and result["all"]["no_task_below_0"]
    with bad_input("share no task"):
        compare(network_success([table("s", {"straight": [0.5]})]), network_success([table("l", {"left": [0.5]})]),
                tmp_path / "out")
    crossed = tmp_path / "crossed.json"  # a network on another task than its own is not a recipe's score
    crossed.write_text(json.dumps([{"checkpoint": "x.pt", "task": "left", "trained_on": "right", "success_rate": 1}]))
    with bad_input("evaluates a right network on left"):
        network_success([crossed])


def test_compare_with_the_planner_resamples_its_scenes(monkeypatch, tmp_path, bad_input):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    from ceiling import check_same_scenes, compare, planner_success

    scenes = tmp_path / "left_scenes.json"  # oracle.py's file: the planner's outcome scene by scene
    scenes.write_text(json.dumps({"scene_success": [True] * 8 + [False] * 2, "scene_crashed": [False] * 10}))
    planner = planner_success([scenes])
    assert planner == {"left": [1.0] * 8 + [0.0] * 2}
    compare({"left": [0.10, 0.70, 0.74, 0.78]}, planner, tmp_path / "out", baseline="scenes")
    left = json.loads((tmp_path / "out" / "compare.json").read_text())["tasks"]["left"]
    assert left["baseline_scenes"] == 10 and left["baseline_mean"] == pytest.approx(0.8)
    assert left["diff"] == pytest.approx(0.58 - 0.8) and left["diff_low"] < 0.58 - 0.8 < left["diff_high"]
    assert left["iqm"] == pytest.approx(0.72)  # the middle two of four: not the mean (0.58)
    assert "baseline_iqm" not in left  # scenes of 0s and 1s have no IQM worth giving
    with bad_input("is not an oracle.py <task>_scenes.json"):
        planner_success([tmp_path / "out" / "compare.json"])
    with bad_input("two planner files for left"):
        planner_success([scenes, scenes])
    table = tmp_path / "evaluation.json"  # 200 scenes are not the planner's 10
    table.write_text(json.dumps([{"checkpoint": "a.pt", "task": "left", "trained_on": "left", "episodes": 200,
                                  "success_rate": 0.7}]))
    with bad_input("played 200 left scenes, the planner 10: evaluate it with --episodes 10"):
        check_same_scenes([table], planner)


def test_summary_without_the_runs_it_names_is_one_line(monkeypatch, tmp_path, bad_input):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    from ceiling import summary

    table = tmp_path / "evaluation.json"  # what `evaluate --checkpoint` writes, its runs since removed
    gone = tmp_path / "runs" / "left_dueling_scratch_seed0" / "checkpoints" / "last.pt"
    table.write_text(json.dumps([{"checkpoint": str(gone), "trained_on": "left", "task": "left", "episodes": 300,
                                  "success_rate": 0.8}]))
    with bad_input(rf"^error: {gone} is missing \(2 files in all\): --summary reads the run.json and checkpoint"):
        summary([table], tmp_path / "out", overwrite=False)
    assert not (tmp_path / "out").exists()
