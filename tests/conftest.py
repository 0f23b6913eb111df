"""Shared helpers: run the real CLI on tiny budgets."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# A few short episodes: 5 s scenes, updates from the 8th step, evaluation on 2 scenes.
TINY = ["train.episodes=4", "env.duration=5", "algo.warmup_steps=8", "train.eval_every=2", "train.eval_episodes=2",
        "train.final_eval_episodes=2", "train.checkpoint_every=2", "train.progress=false", "algo.batch_size=16"]


def cli(module: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "WANDB_SILENT": "true", "HYDRA_FULL_ERROR": "0"}
    env.pop("WANDB_API_KEY", None)
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=cwd or REPO,
                          env=env, timeout=600)


def train(runs_dir: Path, *overrides: str, tiny: bool = True) -> subprocess.CompletedProcess:
    return cli("trl_torchrl.train", f"runs_dir={runs_dir}", *(TINY if tiny else []), *overrides)


def rows(path: Path, drop=("wall_time",)) -> list[dict]:
    with path.open() as f:
        return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(f)]


@pytest.fixture(scope="session")
def expert_runs(tmp_path_factory) -> Path:
    """Tiny finished dueling and dqn runs on `straight`, as experts for transfer tests."""
    runs = tmp_path_factory.mktemp("experts")
    for algo in ("dueling", "dqn"):
        out = train(runs, "task=straight", f"algo={algo}")
        assert out.returncode == 0, out.stderr
    return runs
