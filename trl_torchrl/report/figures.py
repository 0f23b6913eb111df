"""The paper's figures from runs: each function returns a matplotlib Figure (None when the runs hold no data for
it). Curves are means across seeds with a 95% bootstrap band; per-run curves are smoothed first.

Figures are built with matplotlib's object API (no pyplot): no global backend or figure state, so the same
functions serve scripts, headless CI and notebooks."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

from trl_torchrl.report import stats
from trl_torchrl.report.runs import Run, longest, main_recipe, select
from trl_torchrl.report.tables import cell_matrix, transfer_cells

TASKS = ("left", "straight", "right")
ALGO_LABEL = {"dqn": "DQN", "dueling": "dueling DQN"}
ALGO_COLOR = {"dqn": "tab:blue", "dueling": "tab:orange"}
# a second recipe's algos in hues of their own (with a dashed line), so the bands tell apart at a glance
RECIPE_COLORS = [ALGO_COLOR, {"dqn": "tab:green", "dueling": "tab:purple"}]
ARM_COLORS = ["tab:green", "tab:purple", "tab:red", "tab:cyan", "tab:olive"]  # hues apart from each other


def _band(ax, curves: list, label: str, color: str, x0: int = 1, ls: str = "-") -> None:
    mean, lo, hi = stats.curve_band(curves)
    x = np.arange(x0, x0 + mean.size)
    ax.plot(x, mean, color=color, label=f"{label} (n={len(curves)})", lw=1.4, ls=ls)
    if not np.isnan(lo).all():
        ax.fill_between(x, lo, hi, color=color, alpha=0.2, lw=0)


def _recipes(runs: list[Run]) -> list[str]:
    """The recipes of `runs`, the main one first (drawn solid; the others dashed)."""
    main = main_recipe(runs)
    return [main, *sorted({r.recipe for r in runs} - {main})]


def training_curves(runs: list[Run], column: str, ylabel: str, window: int = 100) -> Figure | None:
    """Figs. 5-7: `column` of episodes.csv (return, distance, speed) vs training episode, per task, DQN vs dueling,
    from-scratch runs at the task's largest budget; a second recipe (the paper's agent) dashed."""
    scratch = [r for r in runs if r.source is None]
    tasks = [t for t in TASKS if select(scratch, task=t)]
    if not tasks:
        return None
    recipes = _recipes(scratch)
    fig = Figure(figsize=(max(6.0, 4.2 * len(tasks)), 3.4))
    axes = fig.subplots(1, len(tasks), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        longest_runs = longest(select(scratch, task=task))
        for k, recipe in enumerate(recipes):
            for algo, label in ALGO_LABEL.items():
                group = select(longest_runs, algo=algo, recipe=recipe)
                if group:
                    _band(ax, [stats.smooth(r.episodes[column], window) for r in group],
                          label + (f" ({recipe})" if len(recipes) > 1 else ""),
                          RECIPE_COLORS[min(k, len(RECIPE_COLORS) - 1)][algo], ls="-" if k == 0 else "--")
        shortest = min((len(r.episodes) for r in longest_runs), default=window)
        ax.set(title=task + (f" (runs of {shortest} episodes: averaged since the first)" if shortest < window else ""),
               xlabel="training episode", ylabel=ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{ylabel} during training\n({window}-episode moving average; mean over seeds, 95% band)",
                 fontsize=10)
    fig.tight_layout()
    return fig


def return_bars(cells: pd.DataFrame, title: str, scratch: dict[tuple, float] | None = None, mode: str = ""
                ) -> Figure | None:
    """Figs. 8-9: greedy `return` of `cells` (rows with source, algo, task: transfer runs, or the evaluations of
    `python -m trl_torchrl.evaluate --matrix`), one panel per source task, bars per target task and algo: the mean
    over a bar's rows with its 95% CI (over seeds, from 2 rows); `scratch[(source, algo, target)]` is drawn as a
    black tick. `mode` labels the panels."""
    sources = [s for s in TASKS if not cells.empty and (cells["source"] == s).any()]
    if not sources:
        return None
    fig = Figure(figsize=(max(6.0, 4.2 * len(sources)), 3.6))
    axes = fig.subplots(1, len(sources), squeeze=False, sharey=True)
    width = 0.38
    for ax, source in zip(axes[0], sources):
        for k, algo in enumerate(ALGO_LABEL):
            for i, target in enumerate(TASKS):
                group = cells[(cells["source"] == source) & (cells["algo"] == algo) & (cells["task"] == target)]
                if group.empty:
                    continue
                mean, lo, hi = stats.bootstrap_ci(group["return"].to_numpy(dtype=float))
                err = None if np.isnan(lo) else [[mean - lo], [hi - mean]]
                x = i + (k - 0.5) * width
                ax.bar(x, mean, width, color=ALGO_COLOR[algo], yerr=err, capsize=3, label=f"{ALGO_LABEL[algo]} + TL")
                if (source, algo, target) in (scratch or {}):
                    ax.hlines(scratch[(source, algo, target)], x - width / 2, x + width / 2, color="k")
        ax.set_xticks(range(len(TASKS)), [f"target: {t}" for t in TASKS])
        ax.set_xlim(-0.6, len(TASKS) - 0.4)
        ax.set(title=f"source: {source}" + (f" ({mode})" if mode else ""), ylabel="final greedy return")
        ax.grid(alpha=0.3, axis="y")
        handles, labels = ax.get_legend_handles_labels()
        uniq = dict(zip(labels, handles))  # one entry per algo, not per bar
        ax.legend(uniq.values(), uniq.keys(), fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def heatmaps(cells: pd.DataFrame, metric: str, title: str, mode: str = "") -> Figure | None:
    """Fig. 10: mean `metric` of `cells` (rows as for `return_bars`), target task (rows) x source task (columns),
    DQN + TL and dueling + TL side by side. `mode` labels the panels."""
    frames = {a: cell_matrix(cells[cells["algo"] == a], metric) for a in ALGO_LABEL if not cells.empty}
    frames = {a: f for a, f in frames.items() if not f.empty}
    if not frames:
        return None
    fig = Figure(figsize=(max(6.0, 4.4 * len(frames)), 3.8))
    axes = fig.subplots(1, len(frames), squeeze=False)
    for ax, (algo, frame) in zip(axes[0], frames.items()):
        im = ax.imshow(frame.to_numpy(), vmin=0, vmax=1, cmap="viridis")
        ax.set_xticks(range(frame.shape[1]), frame.columns)
        ax.set_yticks(range(frame.shape[0]), frame.index)
        ax.set(xlabel="source task", ylabel="target task",
               title=f"{ALGO_LABEL[algo]} + TL" + (f" ({mode})" if mode else ""))
        for i in range(frame.shape[0]):
            for j in range(frame.shape[1]):
                v = frame.iat[i, j]
                if not np.isnan(v):
                    ax.text(j, i, f"{v:.2f}", ha="center", va="center", color="w" if v < 0.6 else "k")
        fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def transfer_bars(runs: list[Run]) -> Figure | None:
    """Figs. 8-9 from runs: final greedy return of transfer runs (95% CI over seeds); the from-scratch mean of each
    target at the same budget is the black tick."""
    cells = transfer_cells(runs)
    scratch = {}
    for (source, algo, target), group in ([] if cells.empty else cells.groupby(["source", "algo", "task"])):
        base = select(runs, source=None, algo=algo, task=target, budget=group["budget"].iloc[0])
        if base:
            scratch[(source, algo, target)] = float(np.mean([r.eval["return"] for r in base]))
    return return_bars(cells, "Final greedy return after transfer\n(bars: mean over seeds, 95% CI; black tick: from "
                              "scratch)", scratch)


def transfer_heatmaps(runs: list[Run], metric: str = "success_rate") -> Figure | None:
    """Fig. 10 from runs: final greedy `metric` of transfer runs (mean over seeds)."""
    return heatmaps(transfer_cells(runs), metric, f"{metric.replace('_', ' ')} after transfer (mean over seeds)")


def _transfer_budget(runs: list[Run], **where) -> str | None:
    """The most common budget of the transfer runs matching `where` (None without any): the budget their
    from-scratch baselines are drawn at."""
    budgets = Counter(r.budget for r in select(runs, **where) if r.source is not None)
    return budgets.most_common(1)[0][0] if budgets else None


def _arms(runs: list[Run], task: str, algo: str) -> dict[str, list[Run]]:
    """From-scratch and transfer runs of `task` and `algo` by arm, at the transfer runs' budget."""
    budget = _transfer_budget(runs, task=task, algo=algo)
    if budget is None or not select(runs, task=task, algo=algo, source=None, budget=budget):
        return {}
    arms: dict[str, list[Run]] = {}
    for r in sorted(select(runs, task=task, algo=algo, budget=budget), key=lambda r: (r.source is not None, r.arm)):
        arms.setdefault(r.arm, []).append(r)
    return arms


def _with_without(runs: list[Run], task: str, algo: str, curves, **axes_kw) -> Figure | None:
    """One curve (mean and band over seeds) per arm, from scratch in grey; `curves(group)` gives the per-run curves
    of an arm and the episode they start at, or None to leave the arm out."""
    arms = _arms(runs, task, algo)
    if not arms:
        return None
    fig = Figure(figsize=(5.5, 3.6))
    ax = fig.subplots()
    for k, (arm, group) in enumerate(arms.items()):
        drawn = curves(group)
        if drawn is not None:
            color = "tab:gray" if arm == "scratch" else ARM_COLORS[k % len(ARM_COLORS)]
            _band(ax, drawn[0], f"{ALGO_LABEL[algo]} {arm}", color, x0=drawn[1])
    ax.set(xlabel="training episode", **axes_kw)
    if axes_kw.get("yscale") == "log":  # plain numbers at 1-2-5 ticks, not 2x10^0
        ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def cumulative_reward(runs: list[Run], task: str = "left", algo: str = "dueling") -> Figure | None:
    """Fig. 11: cumulative training reward with and without transfer."""
    return _with_without(runs, task, algo, lambda group: ([np.cumsum(r.episodes["return"]) for r in group], 1),
                         ylabel="cumulative reward", title=f"{task}: with and without transfer")


def td_error(runs: list[Run], task: str = "left", algo: str = "dueling", window: int = 50) -> Figure | None:
    """Fig. 12: TD loss (the paper's "error of Q-table") per training episode with and without transfer."""

    def curves(group):
        # The loss is NaN before the first update (warm-up): curves start where it is defined.
        losses = [r.episodes["td_loss"].dropna().to_numpy() for r in group]
        if min(len(c) for c in losses) == 0:
            return None
        x0 = int(min(r.episodes["td_loss"].first_valid_index() or 0 for r in group)) + 1
        return [stats.smooth(c, window) for c in losses], x0

    return _with_without(runs, task, algo, curves, ylabel="TD loss", yscale="log",
                         title=f"{task}: TD error ({window}-ep avg)")


TAUS = np.linspace(0.0, 1.0, 101)


def _profile(ax, per_task: list[list[float]], label: str, color: str, ls: str = "-") -> None:
    mean, lo, hi = stats.performance_profile(per_task, TAUS)
    ax.plot(TAUS, mean, color=color, ls=ls, lw=1.4, label=f"{label} (n={sum(map(len, per_task))})")
    if not np.isnan(lo).all():
        ax.fill_between(TAUS, lo, hi, color=color, alpha=0.2, lw=0)


def _profile_axes(ax, title: str) -> None:
    ax.set(title=title, xlabel="final success rate tau", ylabel="fraction of runs with success > tau",
           xlim=(0, 1), ylim=(0, 1.02))
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # an axis of no curves has no legend (matplotlib would warn)
        ax.legend(fontsize=8)


def profiles_iva(runs: list[Run]) -> Figure | None:
    """Performance profiles of Section IV.A: per recipe, DQN and dueling DQN trained from scratch (each task's
    largest budget), the fraction of runs with final success above tau averaged over the tasks, with a stratified
    bootstrap 95% band."""
    scratch = [r for r in runs if r.source is None]
    if not scratch:
        return None
    recipes = _recipes(scratch)
    fig = Figure(figsize=(max(5.0, 4.4 * len(recipes)), 3.6))
    for ax, recipe in zip(fig.subplots(1, len(recipes), squeeze=False)[0], recipes):
        tasks = [t for t in TASKS if select(scratch, task=t, recipe=recipe)]
        for algo, label in ALGO_LABEL.items():
            per_task = [[r.eval["success_rate"] for r in select(longest(select(scratch, task=t, recipe=recipe)),
                                                                  algo=algo)] for t in tasks]
            if all(per_task):
                _profile(ax, per_task, label, ALGO_COLOR[algo])
        _profile_axes(ax, f"from scratch, recipe {recipe}\n(tasks: {', '.join(tasks)})")
    fig.tight_layout()
    return fig


def profiles_transfer(runs: list[Run]) -> Figure | None:
    """Performance profiles of transfer: per algo, from scratch and each transfer source, over the targets the
    source was transferred to, at the transfer runs' budget (three-rule transfer only), with stratified bootstrap
    95% bands."""
    transfer = [r for r in runs if r.source is not None and r.init == "scratch"]
    algos = [a for a in ALGO_LABEL if select(transfer, algo=a)]
    if not algos:
        return None
    fig = Figure(figsize=(max(5.0, 4.4 * len(algos)), 3.6))
    drawn = False
    for ax, algo in zip(fig.subplots(1, len(algos), squeeze=False)[0], algos):
        budget = _transfer_budget(transfer, algo=algo)
        targets = [t for t in TASKS if select(transfer, algo=algo, task=t, budget=budget)
                   and select(runs, algo=algo, task=t, source=None, budget=budget)]
        arms = {"scratch": [select(runs, algo=algo, task=t, source=None, budget=budget) for t in targets]}
        for source in TASKS:
            groups = [select(transfer, algo=algo, task=t, source=source, budget=budget) for t in targets]
            if all(groups) and groups:
                arms[f"tl-{source}"] = groups
        if len(arms) < 2:
            continue
        for k, (arm, groups) in enumerate(arms.items()):
            color = "tab:gray" if arm == "scratch" else ARM_COLORS[k % len(ARM_COLORS)]
            _profile(ax, [[r.eval["success_rate"] for r in g] for g in groups], arm, color)
        _profile_axes(ax, f"{ALGO_LABEL[algo]}, {budget}\n(targets: {', '.join(targets)})")
        drawn = True
    if not drawn:
        return None
    fig.tight_layout()
    return fig
