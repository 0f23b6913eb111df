"""Helpers shared by the benchmark scripts: running CLI jobs a few at a time, writing their summaries."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

from trl_torchrl.runs import finished_runs, read_run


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


def train_command(runs_dir: Path, run_name: str, overrides: list[str]) -> list[str] | None:
    """The CLI call that brings run `run_name` to completion: None when finished, a resume when interrupted."""
    meta = read_run(runs_dir / run_name)
    if meta and meta.get("status") == "finished":
        return None
    resume = (runs_dir / run_name / "checkpoints" / "last.pt").is_file()
    return [sys.executable, "-m", "trl_torchrl.train", f"runs_dir={runs_dir}", f"run_name={run_name}",
            "train.progress=false", f"train.resume={str(resume).lower()}", *overrides]


def write_summary(out: str | Path, rows: list[dict]) -> None:
    """<out>/summary.json and summary.csv: one row per measured setting."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(rows, indent=2))
    with (out / "summary.csv").open("w", newline="") as f:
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
