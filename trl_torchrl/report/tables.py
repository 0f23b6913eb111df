"""The report's tables: final greedy performance per setting, and transfer metrics per source -> target pair."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pandas as pd

from trl_torchrl.report import stats
from trl_torchrl.report.runs import Run, select

FINAL_METRICS = ("success_rate", "collision_rate", "no_collision_rate", "return", "distance", "speed")


def final_performance(runs: list[Run]) -> pd.DataFrame:
    """One row per setting and budget (recipes apart): each final-eval metric's mean over seeds with a 95%
    bootstrap CI, and the IQM of the success rate with its CI where there are at least 4 seeds (below that it is
    just a noisier mean)."""
    groups: dict[tuple, list[Run]] = defaultdict(list)
    for r in runs:
        groups[(*r.setting, r.budget)].append(r)
    rows = []
    for (task, algo, source, init, recipe, _), group in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        row = {"recipe": recipe, "task": task, "algo": algo, "arm": group[0].arm, "source": source, "init": init,
               "seeds": " ".join(str(r.seed) for r in group), "n_seeds": len(group), "budget": group[0].budget,
               "eval_episodes": int(np.mean([r.eval["episodes"] for r in group]))}
        for m in FINAL_METRICS:
            row[m], row[f"{m}_lo"], row[f"{m}_hi"] = stats.bootstrap_ci([r.eval[m] for r in group])
        succ = [r.eval["success_rate"] for r in group]
        iqm = stats.iqm_ci([succ]) if len(succ) >= 4 else (float("nan"),) * 3
        row["success_rate_iqm"], row["success_rate_iqm_lo"], row["success_rate_iqm_hi"] = iqm
        rows.append(row)
    return pd.DataFrame(rows)


def aggregate_iqm(runs: list[Run]) -> pd.DataFrame:
    """IQM of final success aggregated over tasks, with a stratified bootstrap 95% CI (seeds resampled within each
    task): one row per recipe, algo, arm and budget, over the tasks it was run on."""
    groups: dict[tuple, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in runs:
        groups[(r.recipe, r.algo, r.arm, r.budget)][r.task].append(r.eval["success_rate"])
    rows = []
    for (recipe, algo, arm, budget), per_task in sorted(groups.items()):
        tasks = sorted(per_task)
        est, lo, hi = stats.iqm_ci([per_task[t] for t in tasks])
        rows.append({"recipe": recipe, "algo": algo, "arm": arm, "budget": budget, "tasks": " ".join(tasks),
                     "n_runs": sum(len(v) for v in per_task.values()), "success_rate_iqm": est,
                     "success_rate_iqm_lo": lo, "success_rate_iqm_hi": hi})
    return pd.DataFrame(rows)


def transfer_metrics(runs: list[Run], threshold: float = 0.5, window: int = 100, first: int = 50
                     ) -> pd.DataFrame:
    """Taylor & Stone's metrics for every (algo, source, target) with transfer runs and from-scratch runs of the
    target at the same budget: jumpstart (mean return and success of the first `first` training episodes),
    asymptotic return (last 100), final greedy success, area ratio (area under the training success curve, transfer
    / scratch) and time to threshold (first episode at which the `window`-episode training success reaches
    `threshold`), with the transfer - scratch differences' 95% CIs over seeds."""
    rows = []
    transferred = sorted({(r.recipe, r.algo, r.source, r.init, r.task) for r in runs if r.source is not None})
    for recipe, algo, source, init, target in transferred:
        tl = select(runs, recipe=recipe, algo=algo, source=source, init=init, task=target)
        base = select(runs, recipe=recipe, algo=algo, source=None, task=target, budget=tl[0].budget)
        if not base:  # the metrics compare learners of one recipe at one budget
            continue
        row = {"recipe": recipe, "algo": algo, "source": source, "init": init, "target": target, "n_tl": len(tl),
               "n_scratch": len(base)}
        per_run = {
            "jumpstart_return": lambda r: stats.jumpstart(r.episodes["return"], first),
            "jumpstart_success": lambda r: stats.jumpstart(r.episodes["success"], first),
            "asymptotic_return": lambda r: stats.asymptotic(r.episodes["return"]),
        }
        for name, fn in per_run.items():
            a, b = [fn(r) for r in tl], [fn(r) for r in base]
            row[f"{name}_tl"], row[f"{name}_scratch"] = float(np.mean(a)), float(np.mean(b))
            row[f"{name}_diff"], row[f"{name}_diff_lo"], row[f"{name}_diff_hi"] = stats.diff_ci(a, b)
        a, b = [r.eval["success_rate"] for r in tl], [r.eval["success_rate"] for r in base]
        row["final_success_tl"], row["final_success_scratch"] = float(np.mean(a)), float(np.mean(b))
        row["final_success_diff"], row["final_success_diff_lo"], row["final_success_diff_hi"] = stats.diff_ci(a, b)
        area_tl = np.mean([stats.area(r.episodes["success"]) for r in tl])
        area_base = np.mean([stats.area(r.episodes["success"]) for r in base])
        row["area_ratio"] = float(area_tl / area_base) if area_base > 0 else float("nan")
        for arm, group in (("tl", tl), ("scratch", base)):
            hits = [stats.time_to_threshold(r.episodes["success"], threshold, window) for r in group]
            reached = [h for h in hits if h is not None]
            row[f"time_to_threshold_{arm}"] = float(np.median(reached)) if reached else float("nan")
            row[f"reached_{arm}"] = f"{len(reached)}/{len(group)}"
        rows.append(row)
    return pd.DataFrame(rows)


def transfer_cells(runs: list[Run]) -> pd.DataFrame:
    """One row per transfer run (weight reuse runs excluded; the paper's matrix is the three-rule transfer): its
    task, source, algo, budget and final greedy metrics, the form `figures.return_bars` and `cell_matrix` read."""
    return pd.DataFrame([{**r.eval, "task": r.task, "source": r.source, "algo": r.algo, "budget": r.budget}
                         for r in runs if r.source is not None and r.init == "scratch"])


def cell_matrix(cells: pd.DataFrame, metric: str = "success_rate") -> pd.DataFrame:
    """Mean `metric` over the rows of `cells` (any rows with task, source and `metric`: transfer runs, or the
    evaluations of `python -m trl_torchrl.evaluate --matrix`): rows target task, columns source task, those without
    a value left out."""
    if cells.empty:
        return pd.DataFrame()
    tasks = ["left", "straight", "right"]
    frame = pd.DataFrame(np.nan, index=pd.Index(tasks, name="target"), columns=pd.Index(tasks, name="source"))
    for (target, source), group in cells.groupby(["task", "source"]):
        frame.loc[target, source] = float(np.mean(group[metric].to_numpy(dtype=float)))
    return frame.dropna(how="all").dropna(axis=1, how="all")


def transfer_matrix(runs: list[Run], algo: str, metric: str = "success_rate") -> pd.DataFrame:
    """Mean final `metric` of the transfer runs of `algo`: rows target task, columns source task (weight reuse
    runs excluded; the paper's matrix is the three-rule transfer)."""
    cells = transfer_cells(runs)
    return cell_matrix(cells[cells["algo"] == algo] if not cells.empty else cells, metric)


CROSSEVAL_TOLERANCE = 0.03  # the most highway-env success may differ from the batched backend's (issue 17)


def crosseval(runs: list[Run]) -> pd.DataFrame:
    """The batched backend against highway-env, per IV.A cell (from-scratch runs of one recipe, task, algo and
    budget) over the seeds evaluated in both (eval.json on the batched backend, eval_highway.json): mean success of
    each (`_batched_success`), the paired difference highway - batched with a 95% bootstrap CI over seeds, and
    whether that CI lies within +-CROSSEVAL_TOLERANCE; then per recipe one row "all" (`_pooled_crosseval`)."""
    cells: dict[tuple, list[Run]] = defaultdict(list)
    for r in runs:
        if r.source is None and r.crosseval is not None and r.eval.get("eval_backend") == "batched":
            cells[(r.recipe, r.task, r.algo, r.budget)].append(r)
    rows = []
    for (recipe, task, algo, budget), group in sorted(cells.items()):
        batched = np.array([_batched_success(r) for r in group])
        highway = np.array([r.crosseval["success_rate"] for r in group])
        rows.append({"recipe": recipe, "task": task, "algo": algo, "budget": budget,
                     "seeds": " ".join(str(r.seed) for r in group),
                     "n_seeds": len(group), "batched_success": float(batched.mean()),
                     "highway_success": float(highway.mean()),
                     "batched_episodes": int(np.mean([_batched_scenes(r) for r in group])),
                     "highway_episodes": int(np.mean([r.crosseval["episodes"] for r in group])),
                     **dict(zip(("diff", "diff_lo", "diff_hi"), stats.bootstrap_ci(highway - batched)))})
    for recipe in sorted({key[0] for key in cells}):
        rows.append(_pooled_crosseval(recipe, [g for key, g in sorted(cells.items()) if key[0] == recipe]))
    frame = pd.DataFrame(rows)
    if not frame.empty:
        frame["within_tolerance"] = ((frame["diff_lo"] >= -CROSSEVAL_TOLERANCE)
                                     & (frame["diff_hi"] <= CROSSEVAL_TOLERANCE))
    return frame


def _batched_success(r: Run) -> float:
    """A cross-evaluated run's batched success: on the cross-evaluation's own batched scenes where it kept them
    (more than eval.json's), else eval.json's."""
    scenes = r.crosseval.get("batched_scene_success")
    return float(np.mean(scenes)) if scenes else r.eval["success_rate"]


def _batched_scenes(r: Run) -> int:
    return len(r.crosseval.get("batched_scene_success") or []) or r.eval["episodes"]


def _pooled_crosseval(recipe: str, cells: list[list[Run]]) -> dict:
    """One recipe's cells pooled: the mean difference over every seed, its CI resampling seeds within cells and,
    where every run holds its per-scene successes on both backends (all on the same scene sets), also each
    backend's scenes, jointly over the networks (`resampled` says which)."""
    diffs = [np.array([r.crosseval["success_rate"] - _batched_success(r) for r in g]) for g in cells]
    est, lo, hi = stats.stratified_ci(diffs, lambda *d: np.concatenate(d, axis=-1).mean(-1))
    resampled = "seeds"
    per_scene = {k: [[r.crosseval.get(k) or [] for r in g] for g in cells]
                 for k in ("scene_success", "batched_scene_success")}
    # one scene set per backend, every run on all of it: then the scenes can be resampled jointly
    if all(len({len(v) for cell in lists for v in cell} - {0}) == 1 and all(v for cell in lists for v in cell)
           for lists in per_scene.values()):
        est, lo, hi = stats.scene_network_diff_ci(*(list(map(np.array, per_scene[k]))
                                                    for k in ("scene_success", "batched_scene_success")))
        resampled = "scenes and seeds"
    every = [r for g in cells for r in g]
    return {"recipe": recipe, "task": "all", "algo": "all", "budget": "", "seeds": "",
            "n_seeds": len(every), "batched_success": float(np.mean([_batched_success(r) for r in every])),
            "highway_success": float(np.mean([r.crosseval["success_rate"] for r in every])),
            "batched_episodes": int(np.mean([_batched_scenes(r) for r in every])),
            "highway_episodes": int(np.mean([r.crosseval["episodes"] for r in every])),
            "diff": float(est), "diff_lo": float(lo), "diff_hi": float(hi), "resampled": resampled}
