"""`python -m trl_torchrl.evaluate`: greedy evaluation of checkpoints on driving tasks, of the zoo's shipped agents,
or the source x target transfer matrix (CSV / JSON and the Figs. 8-10 PNGs)."""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from trl_torchrl import checkpoint, zoo
from trl_torchrl.checkpoint import CheckpointError
from trl_torchrl.config import check_env_settings
from trl_torchrl.envs import TASKS
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.evaluation import build_matrix, checkpoint_episodes, evaluate_checkpoint, summarize
from trl_torchrl.runs import ExpertError


def evaluate_zoo(episodes: int, backend: str) -> list[dict[str, Any]]:
    """Each shipped agent on its own task, beside the evaluation the zoo's index lists for it."""
    cells, entries = [], zoo.entries()
    progress = CellProgress(len(entries), episodes)
    for entry in entries:
        results, _ = checkpoint_episodes(zoo.ZOO_DIR / entry["file"], entry["task"], episodes, backend,
                                         on_episode=progress.episode)
        metrics = summarize(results)
        progress.cell(f"{entry['file']} on {entry['task']}: success {metrics['success_rate']:.2f}")
        cells.append({"mode": "zoo", "checkpoint": entry["file"], "trained_on": entry["task"], "algo": entry["algo"],
                      "recipe": entry["recipe"], "task": entry["task"], "backend": backend, **metrics,
                      "listed_success_rate": entry["eval"]["success_rate"],
                      "listed_episodes": entry["eval"]["episodes"], "listed_backend": entry["eval"]["eval_backend"]})
    return cells


class CellProgress:
    """The command's progress on stderr: a line per cell as it is done, numbered (of `cells`, where known), with the
    time so far; and within a cell (highway-env plays a few episodes a second) a bar over its `episodes` in a
    terminal, or in a log a line every `every` seconds."""

    def __init__(self, cells: int | None, episodes: int, every: float = 60.0, clock=time.perf_counter) -> None:
        self.cells, self.episodes, self.every, self.clock = cells, episodes, every, clock
        self.t0 = self.last = clock()
        self.done, self.successes, self.bar = 0, [], None

    def _number(self) -> str:
        return f"[{self.done + 1}" + (f"/{self.cells}]" if self.cells is not None else "]")

    def episode(self, metrics: dict[str, Any]) -> None:
        """One episode of the current cell has ended."""
        self.successes.append(metrics["success"])
        success = f"{sum(self.successes) / len(self.successes):.2f}"
        if sys.stderr.isatty():
            if self.bar is None:
                self.bar = tqdm(total=self.episodes, desc=self._number(), unit="ep", leave=False, file=sys.stderr,
                                dynamic_ncols=True)
            self.bar.set_postfix(success=success, refresh=False)
            self.bar.update(1)
        elif self.clock() - self.last >= self.every and len(self.successes) < self.episodes:
            self.last = self.clock()
            print(f"{self._number()} {len(self.successes)}/{self.episodes} episodes, success {success} "
                  f"({self.last - self.t0:.0f} s so far)", file=sys.stderr, flush=True)

    def cell(self, line: str) -> None:
        """A cell is done: `line` says what it found."""
        if self.bar is not None:
            self.bar.close()
        self.bar, self.successes, self.last = None, [], self.clock()
        print(f"{self._number()} {line} ({self.last - self.t0:.0f} s so far)", file=sys.stderr, flush=True)
        self.done += 1


MATRIX_METRICS, MATRIX_MODES = ("no_collision_rate", "success_rate"), ("zero_shot", "transfer")
MATRIX_FIGURES = [f"{stem}_{mode}.png" for mode in MATRIX_MODES
                  for stem in (*(f"heatmap_{metric}" for metric in MATRIX_METRICS), "returns")]


def plot_matrix(cells: list[dict[str, Any]], out: Path, replace: bool = False) -> list[Path]:
    """Fig. 10 heat maps (target x source) and Figs. 8-9 return bars of the matrix's cells, one PNG each per mode,
    drawn by the report's figure functions. `replace`: an earlier matrix in `out` is being replaced, and its
    figures that these cells do not draw again (a mode it had) are removed with it."""
    import pandas as pd

    from trl_torchrl.report import figures

    written = []
    for mode, sub in pd.DataFrame(cells).groupby("mode"):
        label, episodes = mode.replace("_", "-"), int(sub["episodes"].iloc[0])
        drawn = {f"heatmap_{metric}_{mode}": figures.heatmaps(
                     sub, metric, f"{metric.replace('_', ' ')} over {episodes} evaluation episodes", label)
                 for metric in MATRIX_METRICS}
        drawn[f"returns_{mode}"] = figures.return_bars(sub, f"greedy return over {episodes} evaluation episodes",
                                                       mode=label)
        for stem, fig in drawn.items():
            if fig is not None:
                written.append(out / f"{stem}.png")
                fig.savefig(written[-1], dpi=110)
    if replace:  # only the names a matrix draws: --out may hold other figures
        for stale in {out / name for name in MATRIX_FIGURES} - set(written):
            stale.unlink(missing_ok=True)
    return written


def check_checkpoints(paths: list[str | Path], task: str, backend: str) -> None:
    """Every checkpoint in `paths` loads, and the env settings it was trained with build on `backend`: checked for
    all of them before any cell runs, so that a bad second path does not stop the work after the first's cells.
    Raises CheckpointError naming the fix."""
    for path in paths:
        env_cfg = checkpoint.load(path)["config"]["env"]
        try:
            check_env_settings(task, env_cfg["action"], env_cfg, backend)
        except ValueError as err:
            fix = " (here: --backend highway)" if backend == "batched" else ""
            raise CheckpointError(f"{path} cannot be evaluated on the {backend} backend: {err}{fix}") from None


def evaluate_checkpoints(paths: list[str], tasks: list[str], episodes: int, online: bool = False,
                         backend: str = "highway") -> list[dict[str, Any]]:
    """Every checkpoint on every task, one progress line per cell on stderr."""
    cells, todo = [], [(p, t) for p in paths for t in tasks]
    progress = CellProgress(len(todo), episodes)
    for path, task in todo:
        cells.append(evaluate_checkpoint(path, task, episodes, online, backend, on_episode=progress.episode))
        progress.cell(f"{path} on {task}: success {cells[-1]['success_rate']:.2f}")
    return cells


def row(c: dict) -> str:
    """A cell's console line; the checkpoint it names tells apart cells of one algo and task (the zoo's recipes)."""
    line = (f"{c.get('mode', 'eval'):>9} {c['algo']:>7} {c.get('source', c['trained_on']):>8} -> {c['task']:<8} "
            f"success {c['success_rate']:.2f}  no-collision {c['no_collision_rate']:.2f}  return {c['return']:.2f}"
            f"  ({c['episodes']} episodes, {c.get('backend', 'highway')}"
            + (", online weights" if c.get("weights") == "online" else "") + ")")
    if "listed_success_rate" in c:
        line += f"  listed {c['listed_success_rate']:.2f} ({c['listed_episodes']} episodes, {c['listed_backend']})"
    return line + (f"  {c['checkpoint']}" if "checkpoint" in c else "")


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser(
        prog="python -m trl_torchrl.evaluate",
        description="Greedy evaluation of checkpoints on driving tasks, or the source x target transfer matrix.")
    # one source of cells: --checkpoint, --matrix or --zoo
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--checkpoint", nargs="+", default=[], help="checkpoints (.pt) to evaluate")
    parser.add_argument("--online", action="store_true",
                        help="with --checkpoint: an algo.average run's online network (last.pt) instead of its average")
    parser.add_argument("--tasks", nargs="+", default=None,
                        help="with --checkpoint: target tasks (default: all three)")
    source.add_argument("--matrix", metavar="RUNS_DIR", help="build the transfer matrix from the runs in RUNS_DIR")
    source.add_argument("--zoo", action="store_true", help="list the shipped agents and evaluate each on its task")
    parser.add_argument("--backend", choices=("highway", "batched"), default=None,
                        help="simulator of --checkpoint's and --zoo's evaluation (highway: the reference; batched: all "
                             "scenes at once, those of a batched run's eval.json); default highway")
    parser.add_argument("--episodes", type=int, default=50,
                        help="evaluation episodes per cell, fixed scenes (paper: 10; default 50)")
    parser.add_argument("--out", default="runs/evaluation", help="output directory (default runs/evaluation)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the tables an earlier evaluation left in --out")
    args = parser.parse_args(argv)

    given = [flag for flag, v in (("--tasks", args.tasks), ("--backend", args.backend not in (None, "highway"))) if v]
    if args.matrix and given:
        parser.error(f"--matrix evaluates every source on every target in highway-env: drop {' and '.join(given)}")
    if Path(args.out).exists() and not Path(args.out).is_dir():
        parser.error(f"--out {args.out} is a file: give the directory to write into")
    if args.matrix and not Path(args.matrix).is_dir():
        parser.error(f"--matrix {args.matrix} is not a directory: give the runs directory (runs_dir) of the transfer "
                     "runs")
    if args.zoo and args.tasks:
        parser.error("--zoo evaluates each shipped agent on its own task: drop --tasks")
    args.tasks, args.backend = list(dict.fromkeys(args.tasks or TASKS)), args.backend or "highway"  # each task once
    bad = [t for t in args.tasks if t not in TASKS]
    if bad or args.episodes <= 0 or not (args.checkpoint or args.matrix or args.zoo):
        parser.error(f"unknown task(s) {bad}: valid tasks are {', '.join(TASKS)}" if bad else
                     "--episodes must be positive" if args.episodes <= 0 else
                     "give --checkpoint PATH..., --matrix RUNS_DIR or --zoo")
    name = "zoo" if args.zoo else "matrix" if args.matrix else "evaluation"
    there = [str(p) for p in (Path(args.out) / f"{name}.json", Path(args.out) / f"{name}.csv") if p.exists()]
    if there and not args.overwrite:  # checked before the cells run, which is where the time goes
        parser.error(f"{', '.join(there)} exist: pass --overwrite to replace them, or pick another --out")
    if args.online and not args.checkpoint:
        parser.error("--online plays a checkpoint's online network: give --checkpoint runs/.../checkpoints/last.pt")
    if args.zoo and not zoo.entries():
        parser.error(f"the zoo at {zoo.ZOO_DIR} lists no agents: publish some with "
                     "python -m trl_torchrl.reproduce --publish-zoo")
    try:
        if args.zoo:
            for entry in zoo.entries():
                check_checkpoints([zoo.ZOO_DIR / entry["file"]], entry["task"], args.backend)
            cells = evaluate_zoo(args.episodes, args.backend)
        elif args.matrix:
            progress = CellProgress(None, args.episodes)
            cells = build_matrix(args.matrix, args.episodes, progress.cell, progress.episode)
            if not cells:
                parser.error(f"no finished run with its checkpoints under {args.matrix} (summaries without "
                             "checkpoints/ cannot be played): train some with python -m trl_torchrl.train")
        else:
            check_checkpoints(args.checkpoint, args.tasks[0], args.backend)
            cells = evaluate_checkpoints(args.checkpoint, args.tasks, args.episodes, args.online, args.backend)
    except (CheckpointError, ExpertError) as err:
        fail(str(err))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # the figures before the tables: a command stopped between them finds no tables, so runs again as it was
    figures = plot_matrix(cells, out, replace=bool(there)) if args.matrix else []
    (out / f"{name}.json").write_text(json.dumps(cells, indent=2))
    with (out / f"{name}.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(cells[0]))
        w.writeheader()
        w.writerows(cells)
    for c in cells:
        print(row(c))
    print(f"wrote {out / (name + '.csv')}, {out / (name + '.json')}" + "".join(f", {p}" for p in figures))
