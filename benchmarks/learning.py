r"""Learning benchmark: DQN and dueling DQN at a fixed budget of env steps, against always-accelerate.

    python benchmarks/learning.py --frames 20000 --jobs 2 --runs-dir runs/learning --out DIR \
        --grid left:dueling:0,1,2 straight:dueling:0 right:dueling:0 left:dqn:0

Each grid cell is `task:algo:seeds`. Runs go `--jobs` at a time through the real CLI (`python -m
trl_torchrl.train`); a finished run is skipped and an interrupted one resumed, so the script can be rerun until
done. Every trained agent's greedy success comes from its eval.json (100 fixed evaluation scenes); the baselines
are always-accelerate on the same scenes and, with `--sb3-seeds`, Stable-Baselines3's DQN (benchmarks/sb3_dqn.py).
Extra Hydra overrides after `--` go to every run: the runs train on the config's backend, the batched one
(`-- env.batch_size=32`: its scenes), or with `-- env.backend=highway` in highway-env; the final evaluation is in
highway-env either way (`train.eval_backend`). Writes <out>/summary.json and summary.csv and prints a table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd
import torch
from _common import (add_overwrite, refuse_overwrite, require_results, run_grid, summary_files, train_command,
                     write_summary)

from trl_torchrl.apps import positive_int
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.errors import ArgumentParser
from trl_torchrl.evaluation import run_episodes, summarize
from trl_torchrl.modules import ALGOS
from trl_torchrl.report import stats
from trl_torchrl.runs import read_run


def always_accelerate(task: str, episodes: int) -> dict:
    env = make_env(task)
    top = int(env.action_spec.space.n) - 1

    def policy(td):
        return td.set("action", torch.tensor(top))

    return summarize(run_episodes(env, policy, episodes))


def grid_cell(text: str) -> tuple[str, str, list[int]]:
    """argparse type of a --grid cell, `task:algo:seeds`."""
    try:
        task, algo, seeds = text.split(":")
        seed_list = [int(x) for x in seeds.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not task:algo:seeds (e.g. left:dueling:0,1,2)") from None
    if task not in TASKS or algo not in ALGOS:
        raise argparse.ArgumentTypeError(f"{text!r}: the task is one of {', '.join(TASKS)}, the algo one of "
                                         f"{', '.join(ALGOS)}")
    return task, algo, seed_list


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=positive_int, default=20000)
    parser.add_argument("--jobs", type=positive_int, default=2)
    parser.add_argument("--runs-dir", default="runs/learning")
    parser.add_argument("--out", required=True, help="where summary.json and summary.csv go")
    parser.add_argument("--grid", nargs="+", type=grid_cell,
                        default=[grid_cell(c) for c in ("left:dueling:0,1,2", "straight:dueling:0", "right:dueling:0",
                                                        "left:dqn:0", "straight:dqn:0", "right:dqn:0")])
    parser.add_argument("--eval-episodes", type=positive_int, default=100)
    parser.add_argument("--sb3-seeds", default="",
                        help="also train Stable-Baselines3's DQN with these seeds on every task of the grid, e.g. "
                             "0,1,2 (benchmarks/sb3_dqn.py; pip install 'trl-torchrl[bench]')")
    parser.add_argument("overrides", nargs="*", help="extra Hydra overrides for every run")
    add_overwrite(parser)
    args = parser.parse_args()
    refuse_overwrite(summary_files(args.out), args.overwrite)

    runs_dir = Path(args.runs_dir)
    cells, jobs = [], []
    for task, algo, seeds in args.grid:
        for seed in seeds:
            name = f"{task}_{algo}_scratch_seed{seed}"
            cells.append((task, algo, seed, runs_dir / name))
            cmd = train_command(runs_dir, name, [f"task={task}", f"algo={algo}", f"seed={seed}",
                                                 f"train.frames={args.frames}",
                                                 f"train.final_eval_episodes={args.eval_episodes}", *args.overrides])
            if cmd:
                jobs.append(cmd)
    sb3 = [(task, seed, runs_dir / f"sb3_dqn_{task}_seed{seed}.json")
           for task in sorted({task for task, _, _ in args.grid})
           for seed in (int(s) for s in args.sb3_seeds.split(",") if s)]
    jobs += [[sys.executable, str(Path(__file__).parent / "sb3_dqn.py"), "--task", task, "--seed", str(seed),
              "--frames", str(args.frames), "--eval-episodes", str(args.eval_episodes), "--out", str(path)]
             for task, seed, path in sb3 if not path.is_file()]
    runs_dir.mkdir(parents=True, exist_ok=True)
    run_grid(jobs, args.jobs)
    require_results([d / "eval.json" for *_, d in cells] + [path for _, _, path in sb3])

    rows = []
    for task, algo, seed, run_dir in cells:
        ev = json.loads((run_dir / "eval.json").read_text())
        meta = read_run(run_dir)
        rows.append({"task": task, "algo": algo, "seed": seed, "frames": ev["train_frames"],
                     "episodes": ev["train_episodes"], "success_rate": ev["success_rate"],
                     "no_collision_rate": ev["no_collision_rate"], "return": ev["return"], "speed": ev["speed"],
                     "eval_episodes": ev["episodes"],
                     "episodes_to_80pct": stats.time_to_threshold(pd.read_csv(run_dir / "episodes.csv")["success"],
                                                                  0.8),
                     "wall_s": (pd.Timestamp(meta["finished_at"]) - pd.Timestamp(meta["started_at"])).total_seconds()})
    for task, seed, path in sb3:
        ev = json.loads(path.read_text())
        rows.append({"task": task, "algo": "sb3_dqn", "seed": seed, "frames": ev["frames"], "episodes": None,
                     "success_rate": ev["success_rate"], "no_collision_rate": ev["no_collision_rate"],
                     "return": ev["return"], "speed": ev["speed"], "eval_episodes": ev["episodes"],
                     "episodes_to_80pct": None, "wall_s": ev["wall_s"]})
    for task in sorted({r["task"] for r in rows}):
        base = always_accelerate(task, args.eval_episodes)
        rows.append({"task": task, "algo": "always_accelerate", "seed": None, "frames": 0, "episodes": 0,
                     "success_rate": base["success_rate"], "no_collision_rate": base["no_collision_rate"],
                     "return": base["return"], "speed": base["speed"], "eval_episodes": base["episodes"],
                     "episodes_to_80pct": None, "wall_s": None})
    write_summary(args.out, rows)
    print(pd.DataFrame(rows).to_string(index=False))


if __name__ == "__main__":
    main()
