"""The results report: figures matching the paper's, tables with 95% CIs over seeds, and `summary.md`, which checks
each of the paper's claims against the runs.

    python -m trl_torchrl.report runs/paper_training            # writes runs/paper_training/report/
    python -m trl_torchrl.report runs --out results/paper --overwrite --wandb
"""

from __future__ import annotations

from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from trl_torchrl.report import figures
from trl_torchrl.report.claims import ALIKE_MARGIN, MIN_SEEDS, Claim, check_all
from trl_torchrl.report.runs import Run, load_runs, main_recipe, select, shown
from trl_torchrl.report.tables import (CROSSEVAL_TOLERANCE, aggregate_iqm, crosseval, final_performance,
                                       transfer_metrics)

__all__ = ["FIGURES", "Run", "build_figures", "load_runs", "select", "write_report"]

# file stem -> (what it shows, builder); a builder returns None when the runs hold no data for it. Builders get
# all runs and `a["main"]`, the main recipe's (transfer is run with the default recipe only).
FIGURES: dict[str, tuple[str, Any]] = {
    "fig05_return": ("Fig. 5: return during training", lambda runs, a: figures.training_curves(
        runs, "return", "return", a["window"])),
    "fig06_distance": ("Fig. 6: travelling distance during training", lambda runs, a: figures.training_curves(
        runs, "distance", "distance (m)", a["window"])),
    "fig07_speed": ("Fig. 7: mean speed during training", lambda runs, a: figures.training_curves(
        runs, "speed", "mean speed (m/s)", a["window"])),
    "fig_profiles_iva": ("Performance profiles of final success, from scratch",
                         lambda runs, a: figures.profiles_iva(runs)),
    "fig08_09_transfer_return": ("Figs. 8-9: return after transfer",
                                 lambda runs, a: figures.transfer_bars(a["main"])),
    "fig10_success_heatmap": ("Fig. 10: success after transfer, target x source",
                              lambda runs, a: figures.transfer_heatmaps(a["main"], "success_rate")),
    "fig10_no_collision_heatmap": ("Fig. 10 (paper's count): no-collision rate after transfer",
                                   lambda runs, a: figures.transfer_heatmaps(a["main"], "no_collision_rate")),
    "fig11_cumulative_reward": ("Fig. 11: cumulative reward with and without transfer",
                                lambda runs, a: figures.cumulative_reward(a["main"], a["task"], a["algo"])),
    "fig12_td_error": ("Fig. 12: TD error with and without transfer",
                       lambda runs, a: figures.td_error(a["main"], a["task"], a["algo"])),
    "fig_profiles_transfer": ("Performance profiles of final success, transfer against scratch",
                              lambda runs, a: figures.profiles_transfer(a["main"])),
}
SECTIONS = {"IV.A": ("fig05_return", "fig06_distance", "fig07_speed", "fig_profiles_iva"),
            "IV.B": ("fig08_09_transfer_return", "fig10_success_heatmap", "fig10_no_collision_heatmap"),
            "IV.C": ("fig11_cumulative_reward", "fig12_td_error", "fig_profiles_transfer")}


def build_figures(runs: list[Run], window: int = 100, task: str = "left", algo: str = "dueling") -> dict[str, Any]:
    """Every figure the runs allow, by file stem (a missing stem: no data for it)."""
    main = main_recipe(runs)
    args = {"window": window, "task": task, "algo": algo, "main": [r for r in runs if r.recipe == main]}
    built = {stem: builder(runs, args) for stem, (_, builder) in FIGURES.items()}
    return {stem: fig for stem, fig in built.items() if fig is not None}


def _md_table(df: pd.DataFrame, columns: dict[str, str]) -> str:
    """A markdown table of `df`'s `columns` (name -> header); `x` and `x_lo`/`x_hi` print as `x [lo, hi]`."""
    lines = ["| " + " | ".join(columns.values()) + " |", "|" + "---|" * len(columns)]
    for _, row in df.iterrows():
        cells = []
        for col in columns:
            v = row[col]
            if isinstance(v, float):
                text = "n/a" if np.isnan(v) else f"{v:.2f}"
                lo, hi = row.get(f"{col}_lo"), row.get(f"{col}_hi")
                if lo is not None and not np.isnan(lo):
                    text += f" [{lo:.2f}, {hi:.2f}]"
                cells.append(text)
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


FINAL_COLUMNS = {"recipe": "recipe", "task": "task", "algo": "algo", "arm": "arm", "seeds": "seeds",
                 "budget": "budget", "success_rate": "success", "success_rate_iqm": "IQM success",
                 "collision_rate": "collision", "return": "return", "speed": "speed"}
IQM_COLUMNS = {"recipe": "recipe", "algo": "algo", "arm": "arm", "budget": "budget", "tasks": "tasks",
               "n_runs": "runs", "success_rate_iqm": "IQM success over tasks"}
COMPARISON_COLUMNS = {"recipe": "recipe", "comparison": "A vs B", "metric": "metric", "strata": "over",
                      "seeds": "seeds A/B", "p_improvement": "P(A > B)", "diff": "A - B", "mdd": "detectable",
                      "verdict": "verdict"}


def _section(title: str, parts: list[str], figure_files: dict[str, Path], out: Path, stems: tuple[str, ...]
             ) -> list[str]:
    lines = [f"## {title}", "", *parts]
    for stem in stems:
        name = FIGURES[stem][0]
        lines += [f"### {name}", ""]
        lines += [f"![{name}]({figure_files[stem].relative_to(out)})" if stem in figure_files
                  else "Not drawn: the runs hold no data for it.", ""]
    return lines


def _table_or(df: pd.DataFrame, columns: dict[str, str], empty: str) -> list[str]:
    return [_md_table(df, columns) if not df.empty else empty, ""]


def _crosseval_text(cross: pd.DataFrame) -> list[str]:
    if cross.empty:
        return ["No run holds both a batched-backend eval.json and a highway-env eval_highway.json.", ""]
    lines = [_md_table(cross, {"recipe": "recipe", "task": "task", "algo": "algo", "budget": "budget",
                               "seeds": "seeds", "batched_success": "batched success",
                               "highway_success": "highway success", "batched_episodes": "batched scenes",
                               "highway_episodes": "highway scenes", "diff": "highway - batched",
                               "within_tolerance": f"CI within +-{CROSSEVAL_TOLERANCE:.2f}"}), ""]
    for _, pooled in cross[cross.task == "all"].iterrows():
        within = "stays within" if pooled["within_tolerance"] else "does not stay within"
        cells = int(((cross.task != "all") & (cross.recipe == pooled["recipe"])).sum())
        lines.append(f"Recipe {pooled['recipe']}, pooled over {pooled['n_seeds']} seeds of {cells} cells: highway-env "
                     f"- batched success is {pooled['diff']:+.3f} [{pooled['diff_lo']:+.3f}, "
                     f"{pooled['diff_hi']:+.3f}]; its 95% CI {within} +-{CROSSEVAL_TOLERANCE:.2f}.")
    scenes = (cross[cross.task == "all"]["resampled"] == "scenes and seeds").all()
    lines += ["", "Per cell the difference is paired by seed (the same network evaluated on both backends), with a "
              "bootstrap CI over seeds; pooled, seeds are resampled within cells"
              + (", and each backend's scenes jointly over the networks (every network plays the same fixed scenes, "
                 "so how hard a scene set happens to be is shared by all of them)." if scenes else
                 ". Where a recipe's runs lack per-scene successes (or differ in their scene sets) that CI leaves out "
                 "the scenes: every network plays the same fixed scenes on each backend, so how hard those two scene "
                 "sets happen to be is shared by all networks (results/fidelity/crosseval_bias/ measures it)."), ""]
    return lines


def summary_markdown(root: Path, runs: list[Run], notes: list[str], claims: list[Claim], final: pd.DataFrame,
                     metrics: pd.DataFrame, figure_files: dict[str, Path], out: Path, threshold: float,
                     iqm: pd.DataFrame, comparisons: pd.DataFrame, cross: pd.DataFrame) -> str:
    budgets = sorted({r.budget for r in runs})
    seeds = sorted({r.seed for r in runs})
    experiments = sorted({r.experiment for r in runs if r.experiment})
    recipes = sorted({r.recipe for r in runs})
    # eval.json files written before train.eval_backend existed were all highway-env evaluations
    sims = sorted({r.eval.get("eval_backend", "highway") for r in runs})
    where = " and ".join({"highway": "in highway-env", "batched": "on the batched backend"}.get(b, b) for b in sims)
    scenes = ", ".join(str(n) for n in sorted({int(r.eval["episodes"]) for r in runs}))
    main = main_recipe(runs)
    parts = [f"# Report: `{shown(root)}`", "",
             (f"{len(runs)} finished runs; experiments: {', '.join(experiments) or 'none named'}; recipes: "
              f"{', '.join(recipes) or 'none'}; budgets: {', '.join(budgets) or 'none'}; seeds: "
              f"{', '.join(map(str, seeds)) or 'none'}. The paper trains 4000 episodes per run and reports single "
              "runs; here every number is over seeds with a 95% percentile-bootstrap CI (no interval with one "
              "seed), and runs of two recipes or two budgets are never pooled. Aggregates over tasks follow "
              "rliable (Agarwal et al. 2021): the interquartile mean (IQM), the probability of improvement and "
              "performance profiles, with stratified bootstrap CIs (seeds resampled within each task; computed "
              "with scipy.stats.bootstrap). Final metrics are greedy evaluations on the runs' fixed evaluation "
              f"scenes ({scenes or 'none'} per run), {where or 'in highway-env'} (eval.json); success = reached the "
              "task's exit without a collision."), ""]
    if notes:
        parts += ["Left out:", *[f"- {n}" for n in notes], ""]
    parts += ["## The paper's claims", "",
              (f"Claims are checked with the {main} recipe's runs; another recipe's runs (the paper's agent) get "
               "rows of their own for the claims they bear on. Each claim compares arm A with arm B over strata "
               "(tasks, or source -> target cells): P(A > B) is the probability that a run of A scores above a run "
               "of B on a stratum (ties 1/2), averaged over the strata; A - B the mean over strata of the "
               "difference of means. Rule for *A beats B*: *supported* when the 95% CI of P(A > B) lies above 0.5 "
               "and that of A - B above 0; *not supported* when the CI of P lies below 0.5 or that of A - B below "
               "0; else *inconclusive*. For *alike*: *supported* when the CI of A - B lies within "
               f"+-{ALIKE_MARGIN:.2f}, *not supported* when it excludes 0, else *inconclusive*. A claim resting on "
               "several comparisons (one per source) is supported when all are and not supported when any is. "
               f"Always *inconclusive* below {MIN_SEEDS} seeds per arm (then no interval is shown). *Detectable* "
               "is the smallest true A - B the seeds detect with 80% power (two-sided, 0.05), from the pooled "
               "seed SD: (z_0.975 + z_0.8) sqrt(sum over strata of sd^2 (1/n_A + 1/n_B)) / strata; a verdict "
               "that is not *supported* says nothing about differences smaller than it."),
              "", "| claim | recipe | figure | verdict | P(A > B) | detectable | evidence |",
              "|---|---|---|---|---|---|---|"]
    for c in claims:
        parts.append(f"| {c.claim} | {c.recipe} | {c.figure} | **{c.verdict}** | {c.p_improvement or 'n/a'} | "
                     f"{c.detectable or 'n/a'} | {c.evidence} |")
    parts.append("")

    def rows_of(df: pd.DataFrame, scratch: bool) -> pd.DataFrame:
        return df[(df["arm"] == "scratch") == scratch] if not df.empty else df

    def comparisons_of(section: str) -> list[str]:
        sub = comparisons[comparisons["section"] == section]
        return ["Every comparison made (probability_of_improvement.csv):", "",
                *_table_or(sub, COMPARISON_COLUMNS, "No comparison: the runs hold no pair of arms for it.")]

    parts += _section("IV.A: training from scratch", [
        "Final greedy performance per setting (mean over seeds, IQM over seeds):", "",
        *_table_or(rows_of(final, True), FINAL_COLUMNS, "No from-scratch runs."),
        "IQM of final success aggregated over tasks (stratified bootstrap CI):", "",
        *_table_or(rows_of(iqm, True), IQM_COLUMNS, "No from-scratch runs."),
        *comparisons_of("IV.A")], figure_files, out, SECTIONS["IV.A"])
    parts += _section("IV.B: evaluation of transferred knowledge", [
        "Final greedy performance per transfer setting:", "",
        *_table_or(rows_of(final, False), FINAL_COLUMNS, "No transfer runs."),
        "IQM of final success aggregated over targets (stratified bootstrap CI):", "",
        *_table_or(rows_of(iqm, False), IQM_COLUMNS, "No transfer runs."),
        *comparisons_of("IV.B")], figure_files, out, SECTIONS["IV.B"])
    transfer_table = _table_or(metrics, {
        "recipe": "recipe", "algo": "algo", "source": "source", "init": "init", "target": "target",
        "n_tl": "TL seeds", "n_scratch": "scratch seeds", "jumpstart_return_diff": "jumpstart (return)",
        "asymptotic_return_diff": "asymptotic (return)", "final_success_diff": "final success",
        "area_ratio": "area ratio (success)", "time_to_threshold_tl": "episodes to threshold, TL",
        "reached_tl": "reached, TL", "time_to_threshold_scratch": "episodes to threshold, scratch",
        "reached_scratch": "reached, scratch"}, "No pair of transfer and from-scratch runs on the same target.")
    if not metrics.empty:
        transfer_table.insert(-1, "\nDifferences are transfer - scratch at the transfer runs' budget; episodes to "
                                  "threshold is the median over the seeds that reached it.")
    parts += _section("IV.C: estimation of TL effectiveness", [
        f"Transfer metrics (threshold: training success {threshold:.2f} over 100 episodes):", "",
        *transfer_table, *comparisons_of("IV.C")], figure_files, out, SECTIONS["IV.C"])
    parts += ["## Cross-evaluation: the batched backend against highway-env", "", *_crosseval_text(cross)]
    return "\n".join(parts)


TABLES = ("final_performance", "transfer_metrics", "iqm", "probability_of_improvement", "crosseval", "claims")


def written_report(out: Path) -> list[Path]:
    """The files of a report already in `out`: what writing another one there would replace."""
    if not out.is_dir():
        return []
    return sorted([*(out / f"{t}.csv" for t in TABLES), out / "summary.md", *(out / f"{f}.png" for f in FIGURES)],
                  key=str)


def write_report(root: str | Path, out: str | Path | None = None, window: int = 100, threshold: float = 0.5,
                 task: str = "left", algo: str = "dueling", experiments: Collection[str] | None = None,
                 overwrite: bool = False) -> dict[str, Any]:
    """Gather the runs under `root` (only those of `experiments`, if given) and write figures (PNG), tables (CSV)
    and summary.md to `out` (default `<root>/report`). An earlier report there is replaced only with `overwrite`
    (FileExistsError otherwise). Returns the written paths and the tables."""
    root = Path(root)
    out = Path(out) if out is not None else root / "report"
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out} is a file, not a directory: pick another --out")
    there = [p for p in written_report(out) if p.exists()]
    if there and not overwrite:  # checked before the runs are read, so a refusal costs nothing
        raise FileExistsError(f"{out} holds a report ({there[0].name}{', ...' if len(there) > 1 else ''}): "
                              "pass --overwrite to replace it, or pick another --out")
    runs, notes = load_runs(root, experiments)
    if not runs:  # a report of nothing would only say "inconclusive" ten times
        which = f" of experiment{'s' if len(experiments) > 1 else ''} {', '.join(experiments)}" if experiments else ""
        left_out = f" ({len(notes)} left out: {notes[0]}{', ...' if len(notes) > 1 else ''})" if notes else ""
        raise FileNotFoundError(f"no finished run{which} under {root}{left_out}")
    out.mkdir(parents=True, exist_ok=True)
    final, metrics = final_performance(runs), transfer_metrics(runs, threshold=threshold)
    iqm, cross = aggregate_iqm(runs), crosseval(runs)
    claims, comparisons = check_all(runs)
    for name, table in zip(TABLES, (final, metrics, iqm, comparisons, cross,
                                    pd.DataFrame([c.row() for c in claims])), strict=True):
        table.to_csv(out / f"{name}.csv", index=False)
    figure_files = {}
    for stem, fig in build_figures(runs, window, task, algo).items():
        figure_files[stem] = out / f"{stem}.png"
        fig.savefig(figure_files[stem], dpi=120)
    (out / "summary.md").write_text(summary_markdown(root, runs, notes, claims, final, metrics, figure_files, out,
                                                     threshold, iqm, comparisons, cross))
    for stale in set(there) - set(figure_files.values()):  # replaced whole, once the new report is written: a
        if stale.suffix == ".png":  # figure the new runs cannot draw must not outlive the report that drew it
            stale.unlink()
    return {"out": out, "replaced": bool(there), "runs": runs, "notes": notes, "figures": figure_files, "final": final,
            "transfer_metrics": metrics, "iqm": iqm, "probability_of_improvement": comparisons,
            "crosseval": cross, "claims": claims}
