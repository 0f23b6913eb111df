"""The batched backend's two frame kernels against each other: the same scenes, the same actions, per episode.

    python benchmarks/kernels.py [--episodes 1000] [--tasks left,straight,right] [--policies brake,accelerate,random]

Both kernels play the first episode of scenes 0..n-1 of stream 0 under each fixed policy (`fidelity.py`'s
`batched_episodes`, float32 state as in training). The scenes and actions are identical, so the fraction of
episodes with the same outcome (crash, arrival and length all equal) measures how often rounding differences
between the compiled (numba) and the torch kernel change an episode; the mean difference per metric comes with
fidelity.py's 95% bootstrap interval (unpaired, so conservative here).
"""

from __future__ import annotations


import numpy as np
import torch
from _common import task_list
from fidelity import POLICIES, RESAMPLES, batched_episodes

from trl_torchrl.apps import positive_int
from trl_torchrl.envs import TASKS
from trl_torchrl.errors import ArgumentParser
from trl_torchrl.report import stats


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=positive_int, default=1000, help="per task, policy and kernel")
    parser.add_argument("--tasks", type=task_list, default=list(TASKS))
    parser.add_argument("--policies", default="brake,accelerate,random")
    args = parser.parse_args()
    policies = args.policies.split(",")
    fixed = [p for p in POLICIES if p != "agent"]
    unknown = [p for p in policies if p not in fixed]
    if unknown:
        parser.error(f"unknown policies {unknown}: choose from {', '.join(fixed)}")
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    for task in args.tasks:
        for policy in policies:
            fast, _ = batched_episodes(task, policy, args.episodes, "numba")
            ref, _ = batched_episodes(task, policy, args.episodes, "torch")
            same = np.mean((fast["crashed"] == ref["crashed"]) & (fast["arrived"] == ref["arrived"])
                           & (fast["length"] == ref["length"]))
            parts = []
            for k in ("crashed", "arrived", "length", "speed"):
                _, lo, hi = stats.diff_ci(fast[k], ref[k], RESAMPLES, seed=rng)
                parts.append(f"{k} {fast[k].mean():.3f} vs {ref[k].mean():.3f} [{lo:+.3f}, {hi:+.3f}]")
            print(f"{task:8s} {policy:10s} same outcome {same:.3f} | " + "; ".join(parts), flush=True)


if __name__ == "__main__":
    main()
