"""Helpers shared by the benchmark scripts: running CLI jobs a few at a time, writing their summaries, refusing
to replace results, turning the project's input errors into one line."""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from hydra import compose, initialize_config_dir

from trl_torchrl.checkpoint import CheckpointError
from trl_torchrl.config import register
from trl_torchrl.envs import TASKS
from trl_torchrl.errors import fail
from trl_torchrl.runs import ExpertError, finished_runs, read_run


CONF = Path(__file__).resolve().parents[1] / "conf"


def compose_config(*overrides: str):
    """The trainer's config for these overrides, as `python -m trl_torchrl.train` composes it."""
    register()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def add_overwrite(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--overwrite", action="store_true", help="replace output files that exist (default: stop)")


def refuse_overwrite(paths: Iterable[str | Path], overwrite: bool) -> None:
    """Stops before any work where a file the run would write exists, unless --overwrite: a rerun must not replace
    committed results by accident."""
    paths = [Path(p) for p in paths]
    files = sorted({str(d) for p in paths for d in p.parents if d.is_file()})
    if files:  # the run would end, after its work, in a mkdir error
        fail(f"{files[0]} is a file, not a directory: pick another --out")
    existing = [str(p) for p in paths if p.exists()]
    if existing and not overwrite:
        fail(f"{', '.join(existing)} exist{'s' if len(existing) == 1 else ''}: pass --overwrite "
             "to replace, or pick another --out")


def task_list(text: str) -> list[str]:
    """argparse type of --tasks: comma-separated task names."""
    tasks = text.split(",")
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown task {', '.join(unknown)}: give some of {','.join(TASKS)}")
    return tasks


@contextmanager
def one_line_errors() -> Iterator[None]:
    """A checkpoint that is missing, corrupt or does not fit the env: the project's one-line error, no traceback."""
    try:
        yield
    except (CheckpointError, ExpertError) as err:
        fail(str(err))


def run_grid(jobs: list[list[str]], parallel: int) -> None:
    pending, running = list(jobs), []
    while pending or running:
        while pending and len(running) < parallel:
            cmd = pending.pop(0)
            print("$", " ".join(cmd), flush=True)
            running.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL))
        time.sleep(2)
        for p in [p for p in running if p.poll() is not None]:
            running.remove(p)
            if p.returncode != 0:
                print(f"job failed ({p.returncode}): {' '.join(p.args)}", file=sys.stderr)


def require_results(paths: Iterable[str | Path]) -> None:
    """After `run_grid`: stop in one line where a job left no result (its error is above), instead of a traceback."""
    missing = [str(p) for p in paths if not Path(p).is_file()]
    if missing:
        raise SystemExit(f"error: no result in {', '.join(missing)}: those jobs failed (their errors above); run the "
                         "same command again to resume them")


def train_command(runs_dir: Path, run_name: str, overrides: list[str]) -> list[str] | None:
    """The CLI call that brings run `run_name` to completion: None when finished, a resume when interrupted."""
    meta = read_run(runs_dir / run_name)
    if meta and meta.get("status") == "finished":
        return None
    resume = (runs_dir / run_name / "checkpoints" / "last.pt").is_file()
    return [sys.executable, "-m", "trl_torchrl.train", f"runs_dir={runs_dir}", f"run_name={run_name}",
            "train.progress=false", f"train.resume={str(resume).lower()}", *overrides]


def summary_files(out: str | Path) -> list[Path]:
    """The files write_summary writes."""
    return [Path(out) / "summary.json", Path(out) / "summary.csv"]


def write_summary(out: str | Path, rows: list[dict]) -> None:
    """<out>/summary.json and summary.csv: one row per measured setting."""
    as_json, as_csv = summary_files(out)
    as_json.parent.mkdir(parents=True, exist_ok=True)
    as_json.write_text(json.dumps(rows, indent=2))
    with as_csv.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def runs_of(roots: list[Path], experiment: str, algo: str) -> dict[tuple[str, str | None], list[Path]]:
    """(task, transfer source) -> the finished run directories of `experiment` with `algo` under any of `roots`
    (read as one: seeds trained apart), by seed."""
    cells: dict[tuple[str, str | None], list[Path]] = {}
    found = [run for root in roots for run in finished_runs(root / experiment)]
    for run_dir, meta in sorted(found, key=lambda r: r[1]["seed"]):
        if meta["algo"] == algo:
            cells.setdefault((meta["task"], meta["transfer"]["source"]), []).append(run_dir)
    return cells
