"""python -m trl_torchrl.report <sweep or runs directory> [--out DIR] [--overwrite] [--wandb]"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from trl_torchrl.apps import fraction, positive_int
from trl_torchrl.envs import TASKS
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.modules import ALGOS
from trl_torchrl.report import write_report


def log_to_wandb(report: dict, root: Path, project: str, group: str | None, mode: str) -> str:
    """Log the report's figures (as images) and tables to one W&B run of job type `report`, in the sweep's group,
    so the dashboard that shows the training runs also shows the paper's figures. Returns the run's directory."""
    import wandb

    if mode == "auto":
        mode = "online" if os.environ.get("WANDB_API_KEY") else "offline"
    experiments = {r.experiment for r in report["runs"] if r.experiment}
    group = group or (experiments.pop() if len(experiments) == 1 else None)
    run = wandb.init(project=project, group=group, job_type="report", mode=mode, dir=str(report["out"]),
                     name=f"report-{group or root.resolve().name}", reinit="finish_previous")  # of the runs
    run.log({f"report/{stem}": wandb.Image(str(path)) for stem, path in report["figures"].items()})
    for name in ("final", "transfer_metrics", "iqm", "probability_of_improvement", "crosseval"):
        if not report[name].empty:
            run.log({f"report/{name}": wandb.Table(dataframe=report[name])})
    run.log({"report/claims": wandb.Table(dataframe=pd.DataFrame([c.row() for c in report["claims"]]))})
    run_dir = run.dir
    run.finish()
    return run_dir


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser(prog="python -m trl_torchrl.report", description=__doc__)
    parser.add_argument("root", type=Path, help="a sweep directory (runs/<experiment>) or any directory of runs")
    parser.add_argument("--out", type=Path, default=None, help="where to write (default: <root>/report)")
    parser.add_argument("--overwrite", action="store_true", help="replace the report already in --out")
    parser.add_argument("--window", type=positive_int, default=100, help="moving-average window of training curves")
    parser.add_argument("--threshold", type=fraction, default=0.5,
                        help="training success rate (100-episode average) for the time-to-threshold metric")
    parser.add_argument("--task", default="left", choices=tuple(TASKS),
                        help="target task of Figs. 11-12 (with vs without transfer)")
    parser.add_argument("--algo", default="dueling", choices=ALGOS, help="algo of Figs. 11-12")
    parser.add_argument("--experiments", nargs="+", default=None,
                        help="only the runs of these experiments (experiment.name; default: every run under root)")
    parser.add_argument("--wandb", action="store_true", help="also log figures and tables to W&B")
    parser.add_argument("--project", default="trl-torchrl", help="W&B project")
    parser.add_argument("--group", default=None, help="W&B group (default: the runs' experiment)")
    parser.add_argument("--mode", default="auto", choices=("auto", "online", "offline"),
                        help="W&B mode (auto: online when WANDB_API_KEY is set)")
    args = parser.parse_args(argv)
    if args.out is None and all((args.root / name).is_file() for name in ("summary.md", "claims.csv")):
        # a report's own folder (results/paper): its runs sit below it, and <root>/report would be a second report
        parser.error(f"{args.root} holds a report (summary.md, claims.csv): give the runs directory under it "
                     f"({args.root / 'runs'} where there is one), or --out to report on every run below it")
    try:
        report = write_report(args.root, args.out, args.window, args.threshold, args.task, args.algo,
                              args.experiments, args.overwrite)
    except FileExistsError as err:
        fail(str(err))
    except FileNotFoundError as err:
        fix = "point the report at a directory of finished runs (runs/<experiment>)"
        fail(f"{err}: {fix}" + (", or check --experiments against their experiment.name" if args.experiments
                                 else "") if str(err).startswith("no finished run") else str(err))
    for note in report["notes"]:
        print(f"note: {note}")
    n = len(report["runs"])
    print(f"{n} run{'s' if n != 1 else ''} -> {report['out']}: {len(report['figures'])} figures, "
          "final_performance.csv, transfer_metrics.csv, iqm.csv, probability_of_improvement.csv, crosseval.csv, "
          "claims.csv, summary.md")
    for c in report["claims"]:
        print(f"  [{c.verdict}] {c.claim} ({c.recipe})")
    if args.wandb:
        print(f"W&B: {log_to_wandb(report, args.root, args.project, args.group, args.mode)}")


if __name__ == "__main__":
    main()
