r"""What the fair planner loses when it knows less: each arm's success against a base planner's on the same scenes.

    python benchmarks/planner_information.py --base results/oracle/fair_m8 \
        --arm "15 rows=results/oracle/observed/rows15" [--arm LABEL=DIR ...] --out results/oracle/observed

Every directory is an `oracle.py` output (summary.json, <task>_scenes.json) on the same scenes. Writes
<out>/summary.md: per arm and task, success / collision / time-out rates and the success difference from the base
with a 95% percentile-bootstrap interval over scenes (paired: the scene-by-scene differences are resampled); and
<out>/information.png, each arm's success with its interval over scenes.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from _common import add_overwrite, refuse_overwrite
from matplotlib.figure import Figure

from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.report.stats import bootstrap_ci


def load(directory: Path) -> dict[str, dict]:
    """task -> its summary row with `scene_success` (per scene, 0/1) added."""
    rows = {r["task"]: r for r in json.loads((directory / "summary.json").read_text())}
    for task, row in rows.items():
        row["scene_success"] = np.asarray(json.loads((directory / f"{task}_scenes.json").read_text())["scene_success"])
    return rows


def plot(plotted: dict[str, list[tuple[str, float, float, float]]], base: str, scenes: int, out: Path) -> None:
    """information.png: per task, each arm's success (a point) with its 95% interval over scenes; the base's
    success a dashed line. Points, not bars: the x axis starts near the lowest interval, not at 0, so that
    differences of 0.01-0.1 show, and a bar from that edge would draw a length that means nothing."""
    lowest = min(lo for rows in plotted.values() for _, _, lo, _ in rows)
    left = max(0.0, np.floor(lowest * 20 - 1) / 20)  # a 0.05 step below the lowest interval's low end
    n_arms = len(next(iter(plotted.values())))
    fig = Figure(figsize=(4.5 * len(plotted) + 2.5, 0.5 * n_arms + 2.2), layout="constrained")
    axes = fig.subplots(1, len(plotted), sharey=True, squeeze=False)
    for ax, (task, rows) in zip(axes[0], plotted.items()):
        labels, means, lows, highs = zip(*rows)
        y = np.arange(len(labels))[::-1]
        ax.errorbar(means, y, xerr=[np.subtract(means, lows), np.subtract(highs, means)], fmt="o", color="tab:blue",
                    ecolor="tab:blue", capsize=3, label="arm's success, 95% interval over scenes")
        ax.axvline(means[0], color="black", lw=0.8, ls="--", label=f"base planner's success ({base})")
        ax.set_yticks(y, labels)
        ax.set_xlim(left, 1.0 + 0.02 * (1.0 - left))  # a margin past 1, where an interval may end
        ax.set_title(task)
        ax.set_xlabel(f"planner success (the axis starts at {left:.2f}, not 0)")
        ax.grid(axis="x", alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="outside lower center", ncols=2, frameon=False)
    fig.suptitle(f"The fair planner knowing less: each arm's success against the base planner's ({base}),\n"
                 f"on the same {scenes} scenes per task", fontsize=10)
    fig.savefig(out, dpi=120)


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", type=Path, required=True, help="the planner the arms are compared with")
    parser.add_argument("--arm", action="append", default=[], metavar="LABEL=DIR", help="an arm: its label and outputs")
    parser.add_argument("--out", type=Path, required=True)
    add_overwrite(parser)
    args = parser.parse_args()
    refuse_overwrite([args.out / "summary.md", args.out / "information.png"], args.overwrite)
    if not (args.base / "summary.json").is_file():
        parser.error(f"--base {args.base}: give an oracle.py output directory (with summary.json)")
    arms = [("base: " + args.base.name, args.base)]
    for spec in args.arm:
        label, sep, directory = spec.partition("=")
        if not sep or not Path(directory, "summary.json").is_file():
            parser.error(f"--arm {spec!r}: give LABEL=DIR, DIR an oracle.py output (with summary.json)")
        arms.append((label, Path(directory)))
    loaded = [(label, load(d)) for label, d in arms]
    base = loaded[0][1]
    tasks = [t for t in base if all(t in rows for _, rows in loaded)]
    lines = ["| arm | task | success [95% CI over scenes] | collision | time-out | success - base [95% CI, paired] |",
             "|---|---|---|---|---|---|"]
    plotted: dict[str, list[tuple[str, float, float, float]]] = {t: [] for t in tasks}
    for label, rows in loaded:
        for task in tasks:
            row, ref = rows[task], base[task]["scene_success"]
            if len(row["scene_success"]) != len(ref):
                fail(f"{label}: {task} has {len(row['scene_success'])} scenes, the base {len(ref)}")
            mean, lo, hi = bootstrap_ci(row["scene_success"])
            d, dlo, dhi = bootstrap_ci(row["scene_success"] - ref)
            diff = "-" if rows is base else f"{d:+.3f} [{dlo:+.3f}, {dhi:+.3f}]"
            lines.append(f"| {label} | {task} | {mean:.3f} [{lo:.3f}, {hi:.3f}] | {row['planner_collision']:.3f} | "
                         f"{row['planner_timeout']:.3f} | {diff} |")
            plotted[task].append((label, mean, lo, hi))
    args.out.mkdir(parents=True, exist_ok=True)
    n = len(next(iter(base.values()))["scene_success"])
    (args.out / "summary.md").write_text(f"{n} scenes per task, the same for every arm.\n\n" + "\n".join(lines) + "\n")
    plot(plotted, args.base.name, n, args.out / "information.png")
    print((args.out / "summary.md").read_text())


if __name__ == "__main__":
    main()
