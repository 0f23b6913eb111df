"""Training cost in highway-env: env steps/s of the training loop against the env alone in one process, peak memory.

    python benchmarks/train_cost.py [--frames 1500] [--rounds 2]

Rounds alternate: the TorchRL highway-env env alone under random actions, then `train` with `env.backend=highway`
(collector, replay, one DQN update per step, target updates, logging) for the same number of steps on the same
task. Both arms step highway-env, so the ratio is what the loop adds to it; the batched backend's learner is
benchmarks/learner.py's. Last line:
`ratio_train=<training steps/s / env-alone steps/s> peak_rss_mb=<max resident memory of this process>`.
"""

from __future__ import annotations

import resource
import statistics
import tempfile
import time
from pathlib import Path

import pandas as pd
import torch
from _common import compose_config

from trl_torchrl.apps import positive_int
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.errors import ArgumentParser
from trl_torchrl.train import train

def env_alone(task: str, frames: int, seed: int) -> float:
    env = make_env(task, seed=seed)
    t0 = time.perf_counter()
    env.rollout(frames, break_when_any_done=False)
    return frames / (time.perf_counter() - t0)


def training(task: str, frames: int, seed: int, runs_dir: Path) -> float:
    cfg = compose_config(f"task={task}", f"seed={seed}", f"train.frames={frames}", "train.eval_every=0",
                         "train.final_eval_episodes=1", "train.progress=false", "algo.warmup_steps=64",
                         "env.backend=highway")
    run_dir = runs_dir / f"cost_seed{seed}"
    train(cfg, run_dir)
    df = pd.read_csv(run_dir / "episodes.csv")
    return float(df["frames"].iloc[-1] / df["wall_time"].iloc[-1])


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="left", choices=list(TASKS))
    parser.add_argument("--frames", type=positive_int, default=1500)
    parser.add_argument("--rounds", type=positive_int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(1)
    alone, trained = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            alone.append(env_alone(args.task, args.frames, seed=r))
            trained.append(training(args.task, args.frames, seed=r, runs_dir=Path(tmp)))
            print(f"round {r}: env alone {alone[-1]:.1f} steps/s, training {trained[-1]:.1f} steps/s", flush=True)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    ratio = statistics.median(trained) / statistics.median(alone)
    print(f"ratio_train={ratio:.3f} peak_rss_mb={peak_mb:.0f}")


if __name__ == "__main__":
    main()
