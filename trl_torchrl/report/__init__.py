"""The results report: figures matching the paper's, tables with 95% CIs over seeds, and `summary.md`, which checks
each of the paper's claims against the runs.

    python -m trl_torchrl.report runs/paper_training            # writes runs/paper_training/report/
    python -m trl_torchrl.report runs --out results/paper --wandb
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from trl_torchrl.report import figures
from trl_torchrl.report.claims import MIN_SEEDS, Claim, check_claims
from trl_torchrl.report.runs import Run, load_runs, select, shown
from trl_torchrl.report.tables import final_performance, transfer_metrics

__all__ = ["FIGURES", "Run", "build_figures", "load_runs", "select", "write_report"]

# file stem -> (what it shows, builder); a builder returns None when the runs hold no data for it.
FIGURES: dict[str, tuple[str, Any]] = {
    "fig05_return": ("Fig. 5: return during training", lambda runs, a: figures.training_curves(
        runs, "return", "return", a["window"])),
    "fig06_distance": ("Fig. 6: travelling distance during training", lambda runs, a: figures.training_curves(
        runs, "distance", "distance (m)", a["window"])),
    "fig07_speed": ("Fig. 7: mean speed during training", lambda runs, a: figures.training_curves(
        runs, "speed", "mean speed (m/s)", a["window"])),
    "fig08_09_transfer_return": ("Figs. 8-9: return after transfer", lambda runs, a: figures.transfer_bars(runs)),
    "fig10_success_heatmap": ("Fig. 10: success after transfer, target x source",
                              lambda runs, a: figures.transfer_heatmaps(runs, "success_rate")),
    "fig10_no_collision_heatmap": ("Fig. 10 (paper's count): no-collision rate after transfer",
                                   lambda runs, a: figures.transfer_heatmaps(runs, "no_collision_rate")),
    "fig11_cumulative_reward": ("Fig. 11: cumulative reward with and without transfer",
                                lambda runs, a: figures.cumulative_reward(runs, a["task"], a["algo"])),
    "fig12_td_error": ("Fig. 12: TD error with and without transfer",
                       lambda runs, a: figures.td_error(runs, a["task"], a["algo"])),
}


def build_figures(runs: list[Run], window: int = 100, task: str = "left", algo: str = "dueling") -> dict[str, Any]:
    """Every figure the runs allow, by file stem (a missing stem: no data for it)."""
    args = {"window": window, "task": task, "algo": algo}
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


def summary_markdown(root: Path, runs: list[Run], notes: list[str], claims: list[Claim], final: pd.DataFrame,
                     metrics: pd.DataFrame, figure_files: dict[str, Path], out: Path, threshold: float) -> str:
    budgets = sorted({r.budget for r in runs})
    seeds = sorted({r.seed for r in runs})
    # eval.json files written before train.eval_backend existed were all highway-env evaluations
    sims = sorted({r.eval.get("eval_backend", "highway") for r in runs})
    where = " and ".join({"highway": "in highway-env", "batched": "on the batched backend"}.get(b, b) for b in sims)
    parts = [f"# Report: `{shown(root)}`", "",
             (f"{len(runs)} finished runs; budgets: {', '.join(budgets) or 'none'}; seeds: "
             f"{', '.join(map(str, seeds)) or 'none'}. The paper trains 4000 episodes per run and reports single "
             "runs; here every number is a mean over seeds with a 95% percentile-bootstrap CI over seeds (no "
             "interval with one seed). Final metrics are greedy evaluations on the runs' fixed evaluation scenes, "
             f"{where or 'in highway-env'} (eval.json); success = reached the task's exit without a collision."), ""]
    if notes:
        parts += ["Left out:", *[f"- {n}" for n in notes], ""]
    parts += ["## The paper's claims", "",
              ("Rule: *supported* when the 95% CI of the difference excludes 0 in the claimed direction (for "
              "'alike': lies within +-0.10), *not supported* when it excludes 0 the other way, else *inconclusive*; "
              f"always *inconclusive* below {MIN_SEEDS} seeds per arm (then no interval is shown)."),
              "", "| claim | figure | verdict | evidence |", "|---|---|---|---|"]
    for c in claims:
        parts.append(f"| {c.claim} | {c.figure} | **{c.verdict}** | {c.evidence} |")
    parts += ["", "## Final greedy performance per setting", ""]
    if final.empty:
        parts.append("No finished runs.")
    else:
        parts.append(_md_table(final, {"task": "task", "algo": "algo", "arm": "arm", "seeds": "seeds",
                                       "budget": "budget", "success_rate": "success", "success_rate_iqm": "IQM",
                                       "collision_rate": "collision", "return": "return", "speed": "speed"}))
    parts += ["", f"## Transfer metrics (threshold: training success {threshold:.2f} over 100 episodes)", ""]
    if metrics.empty:
        parts.append("No pair of transfer and from-scratch runs on the same target.")
    else:
        parts.append(_md_table(metrics, {
            "algo": "algo", "source": "source", "target": "target", "n_tl": "TL seeds", "n_scratch": "scratch seeds",
            "jumpstart_return_diff": "jumpstart (return)", "asymptotic_return_diff": "asymptotic (return)",
            "final_success_diff": "final success", "area_ratio": "area ratio (success)",
            "time_to_threshold_tl": "episodes to threshold, TL", "reached_tl": "reached, TL",
            "time_to_threshold_scratch": "episodes to threshold, scratch", "reached_scratch": "reached, scratch"}))
        parts.append("\nDifferences are transfer - scratch; episodes to threshold is the median over the seeds "
                     "that reached it.")
    parts += ["", "## Figures", ""]
    for stem, (title, _) in FIGURES.items():
        if stem in figure_files:
            parts += [f"### {title}", "", f"![{title}]({figure_files[stem].relative_to(out)})", ""]
        else:
            parts += [f"### {title}", "", "Not drawn: the runs hold no data for it.", ""]
    return "\n".join(parts)


def write_report(root: str | Path, out: str | Path | None = None, window: int = 100, threshold: float = 0.5,
                 task: str = "left", algo: str = "dueling") -> dict[str, Any]:
    """Gather the runs under `root` and write figures (PNG), tables (CSV) and summary.md to `out`
    (default `<root>/report`). Returns the written paths and the tables."""
    root = Path(root)
    out = Path(out) if out is not None else root / "report"
    runs, notes = load_runs(root)
    out.mkdir(parents=True, exist_ok=True)
    final, metrics = final_performance(runs), transfer_metrics(runs, threshold=threshold)
    final.to_csv(out / "final_performance.csv", index=False)
    metrics.to_csv(out / "transfer_metrics.csv", index=False)
    figure_files = {}
    for stem, fig in build_figures(runs, window, task, algo).items():
        figure_files[stem] = out / f"{stem}.png"
        fig.savefig(figure_files[stem], dpi=120)
    claims = check_claims(runs)
    pd.DataFrame([asdict(c) for c in claims]).to_csv(out / "claims.csv", index=False)
    (out / "summary.md").write_text(summary_markdown(root, runs, notes, claims, final, metrics, figure_files, out,
                                                     threshold))
    return {"out": out, "runs": runs, "notes": notes, "figures": figure_files, "final": final,
            "transfer_metrics": metrics, "claims": claims}
