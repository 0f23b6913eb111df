"""Greedy evaluation on fixed scenes: per-episode metrics and their summary.

Evaluation scenes are episodes 0..N-1 of the stream `EVAL_SEED` (see `trl_torchrl.envs.episode_seed`), the same
for every run and disjoint from training streams, so numbers from different runs compare scene for scene.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

EVAL_SEED = 1_000_003  # evaluation stream; training streams use the run's seed (small integers)


def run_episodes(env: EnvBase, policy: TensorDictModuleBase, episodes: int, seed: int = EVAL_SEED
                 ) -> list[dict[str, float]]:
    """Run `episodes` greedy episodes on `env` (a single, unbatched env) and return their metrics."""
    env.set_seed(seed)
    results = []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(episodes):
            td = env.rollout(10_000, policy, break_when_any_done=True)
            nxt = td["next"]
            results.append({
                "return": float(nxt["reward"].sum()),
                "length": int(td.shape[0]),
                "distance": float(nxt["distance"][-1]),
                "speed": float(nxt["speed"].mean()),
                "crashed": float(nxt["crashed"][-1]),
                "arrived": float(nxt["arrived"][-1]),
                "success": float(nxt["success"][-1]),
            })
    return results


def summarize(episodes: list[dict[str, float]]) -> dict[str, Any]:
    """success_rate: arrived at the task's exit without collision; no_collision_rate: the paper's Fig. 10 count."""
    arr = {k: np.array([e[k] for e in episodes], dtype=float) for k in episodes[0]}
    return {
        "episodes": len(episodes),
        "success_rate": float(arr["success"].mean()),
        "no_collision_rate": float(1.0 - arr["crashed"].mean()),
        "collision_rate": float(arr["crashed"].mean()),
        "arrival_rate": float(arr["arrived"].mean()),
        "return": float(arr["return"].mean()),
        "length": float(arr["length"].mean()),
        "distance": float(arr["distance"].mean()),
        "speed": float(arr["speed"].mean()),
    }
