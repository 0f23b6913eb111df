"""The learner's arithmetic floor: how fast a grid of runs can train on this machine, whatever the code around it.

    python benchmarks/learner_floor.py [--runs runs/paper/paper_training] [--threads 2] [--updates 1024]

Counts the floating-point operations of the stacked learner's updates (torch's `FlopCounterMode` on the eager
update, as the trainer drives it: one env step stored, then its updates, the replay's target values refreshed after
each copy; `--updates` should span a target period or more), measures this machine's float32 matmul throughput on
large square matrices (an upper bound on what the learner's small, batched matmuls reach), and divides: the
seed-updates of the grid (`frames` of every `run.json` under `--runs`, one update per frame; or `--seed-updates`)
can take no less than `floor_minutes`. Last line:
`flop_per_seed_update=... matmul_gflops=... grid_seed_updates=... floor_minutes=...`.
"""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

import torch
from _common import compose_config
from learner import stacked, transitions
from torch.utils.flop_counter import FlopCounterMode

from trl_torchrl.apps import non_negative_int, positive_int
from trl_torchrl.envs import TASKS
from trl_torchrl.errors import ArgumentParser
from trl_torchrl.runs import run_files

warnings.filterwarnings("ignore")


def matmul_gflops(n: int = 1024, repeats: int = 20) -> float:
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    t0 = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2 * n**3 * repeats / (time.perf_counter() - t0) / 1e9


def main() -> None:
    ap = ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, default=Path("runs/paper/paper_training"),
                    help="a grid's runs directory: its seed-updates are the frames of its run.json files")
    ap.add_argument("--seed-updates", type=non_negative_int, default=0, help="instead of --runs")
    ap.add_argument("--updates", type=positive_int, default=1024)
    ap.add_argument("--threads", type=positive_int, default=2)
    ap.add_argument("--task", default="left", choices=list(TASKS))
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cfg = compose_config(f"task={args.task}", "env.backend=batched")
    run, _ = stacked(cfg, transitions(cfg, cfg.algo.buffer_size), torch.device("cpu"), 1, False)
    with FlopCounterMode(display=False) as counter:
        run(args.updates)
    per_update = counter.get_total_flops() / args.updates
    gflops = max(matmul_gflops() for _ in range(3))
    total = args.seed_updates or sum(json.loads(f.read_text())["frames"] for f in run_files(args.runs))
    print(f"recipe: {cfg.algo.name} {cfg.algo.encoder} {list(cfg.algo.num_cells)}, batch {cfg.algo.batch_size}, "
          f"{args.threads} thread(s); {args.updates} updates counted; grid: "
          f"{'given' if args.seed_updates else args.runs}")
    print(f"flop_per_seed_update={per_update / 1e6:.1f}M matmul_gflops={gflops:.1f} grid_seed_updates={total} "
          f"floor_minutes={total * per_update / (gflops * 1e9) / 60:.1f}")


if __name__ == "__main__":
    main()
