"""Does the moving average of the weights (algo.average) drive better than the online network it averages?

    python benchmarks/weight_average.py [--root runs/paper ...] --experiment tl_vs_scratch_avg [--experiment ...]
        [--algo dueling] [--out results/weight_average]

A run trained with algo.average plays the final evaluation's fixed scenes twice: with its average (eval.json's
success_rate) and with its online network (eval.json's online.success_rate), which acted and learned throughout,
so the two are the same run's and the comparison is paired. Per experiment and cell (task, source): the seeds,
each network's mean final success and lowest seed, and the mean of the per-seed differences average - online with
its 95% percentile-bootstrap interval over seeds (pairs resampled together); then the same over every cell of an
experiment. Several roots are read as one (seeds trained apart). Writes <out>/summary.json and summary.md.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from _common import add_overwrite, refuse_overwrite, runs_of

from trl_torchrl.errors import ArgumentParser
from trl_torchrl.report import stats
from trl_torchrl.runs import read_eval


def cell_rows(roots: list[Path], experiment: str, algo: str
              ) -> dict[tuple[str, str | None], list[tuple[int, float, float]]]:
    """(task, source) -> [(seed, average success, online success)] of the experiment's averaged runs of `algo`."""
    cells = {cell: [read_eval(d) for d in dirs] for cell, dirs in runs_of(roots, experiment, algo).items()}
    rows = {cell: [(f["seed"], f["success_rate"], f["online"]["success_rate"]) for f in finals if "online" in f]
            for cell, finals in cells.items()}
    return {cell: r for cell, r in sorted(rows.items(), key=lambda c: (c[0][0], c[0][1] or "")) if r}


def compare(rows: list[tuple[int, float, float]]) -> dict:
    average, online = np.array([r[1] for r in rows]), np.array([r[2] for r in rows])
    diff = stats.bootstrap_ci(average - online)
    return {"seeds": [r[0] for r in rows], "average": round(float(average.mean()), 4),
            "online": round(float(online.mean()), 4), "average_min": round(float(average.min()), 4),
            "online_min": round(float(online.min()), 4), "diff": [round(v, 4) for v in diff]}


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, action="append", default=None,
                        help="a runs root (repeatable: the roots' runs are pooled; default runs/paper)")
    parser.add_argument("--experiment", action="append", required=True, help="an experiment directory (repeatable)")
    parser.add_argument("--algo", default="dueling")
    parser.add_argument("--out", type=Path, default=Path("results/weight_average"))
    add_overwrite(parser)
    args = parser.parse_args()
    refuse_overwrite([args.out / "summary.json", args.out / "summary.md"], args.overwrite)
    roots = args.root or [Path("runs/paper")]
    summary, lines = {"roots": [str(r) for r in roots], "algo": args.algo, "experiments": {}}, []
    for experiment in args.experiment:
        cells = cell_rows(roots, experiment, args.algo)
        if not cells:
            parser.error(f"no finished {args.algo} run with algo.average under "
                         f"{', '.join(str(r / experiment) for r in roots)}: train one with "
                         "algo.average=0.9995, or name its experiment directory")
        result = {f"{task}" + (f" from {source}" if source else ""): compare(rows)
                  for (task, source), rows in cells.items()}
        result["all cells"] = compare([r for rows in cells.values() for r in rows])
        summary["experiments"][experiment] = result
        for cell, r in result.items():
            d = r["diff"]
            lines.append(f"| {experiment} | {cell} | {len(r['seeds'])} | {r['online']:.3f} ({r['online_min']:.2f}) | "
                         f"{r['average']:.3f} ({r['average_min']:.2f}) | {d[0]:+.3f} [{d[1]:+.3f}, {d[2]:+.3f}] |")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    table = [("| experiment | cell | runs | online: mean (lowest) | average: mean (lowest) | "
              "average - online [95% CI] |"),
             "|---|---|---|---|---|---|", *lines]
    (args.out / "summary.md").write_text("\n".join(table) + "\n")
    print("\n".join(table))
    print(f"wrote {args.out}/summary.json, summary.md")


if __name__ == "__main__":
    main()
