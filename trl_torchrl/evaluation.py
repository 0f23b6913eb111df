"""Greedy evaluation on fixed scenes: per-episode metrics, their summary, checkpoints on tasks, the transfer matrix.
(The command line is `python -m trl_torchrl.evaluate`, in `apps/evaluate.py`.)

Evaluation scenes are episodes 0..N-1 of the stream `EVAL_SEED` (see `trl_torchrl.envs.episode_seed`), the same
for every run and disjoint from training streams, so numbers from different runs compare scene for scene.
"""

from __future__ import annotations

import copy
import multiprocessing
import os
import signal
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from trl_torchrl import checkpoint
from trl_torchrl.config import env_overrides_from
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.envs.contract import is_whole
from trl_torchrl.runs import ExpertError, find_expert, read_run, run_files
from trl_torchrl.transfer import load_expert

EVAL_SEED = 1_000_003  # evaluation stream; training streams use the run's seed (small integers)


def episode_metrics(*, total_reward: Any, length: Any, mean_speed: Any, distance: Any, crashed: Any, arrived: Any,
                    success: Any = None) -> dict[str, float | int]:
    """One episode's record, as evaluations, training's episodes.csv rows and the benchmarks keep it: its return,
    length (decisions), mean ego speed (m/s), distance travelled (m) and how it ended (0 or 1 each). Values are
    scalars (Python, numpy or one-element tensors) in whatever precision the caller summed them; `success` defaults
    to arrived without a crash."""
    if success is None:
        success = bool(arrived) and not bool(crashed)
    return {"return": float(total_reward), "length": int(length), "distance": float(distance),
            "speed": float(mean_speed), "crashed": int(crashed), "arrived": int(arrived), "success": int(success)}


OnEpisode = Callable[[dict[str, float | int]], None]  # told each episode's metrics as it ends


def run_episodes(env: EnvBase, policy: TensorDictModuleBase, episodes: int, seed: int = EVAL_SEED, first: int = 0,
                 on_episode: OnEpisode | None = None) -> list[dict[str, float | int]]:
    """Run `episodes` greedy episodes on `env` and return their metrics. An unbatched env plays them one after
    another, from scene `first` of the stream on; a batched-backend env (batch size [episodes]) plays them all at
    once, scene b's first episode each. `on_episode` is told each episode's metrics as it ends (an unbatched
    env's: a batched env's all end in the one rollout)."""
    if not is_whole(episodes, 1):
        raise ValueError(f"episodes must be a whole number >= 1, got {episodes!r}")
    env.set_seed(seed)
    if env.batch_size:
        if first:
            raise ValueError("a batched evaluation env plays its scenes from the first: first=0")
        return _batched_episodes(env, policy, episodes)
    if first:  # set_seed started the stream at its scene 0
        scenes = getattr(env, "base_env", env)
        if not hasattr(scenes, "episodes_started"):
            raise ValueError(f"{type(scenes).__name__} has no scene stream position: play it from first=0")
        scenes.episodes_started = first
    results = []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(episodes):
            td = env.rollout(10_000, policy, break_when_any_done=True)
            nxt = td["next"]
            results.append(episode_metrics(
                total_reward=nxt["reward"].sum(), length=td.shape[0], mean_speed=nxt["speed"].mean(),
                distance=nxt["distance"][-1], crashed=nxt["crashed"][-1], arrived=nxt["arrived"][-1],
                success=nxt["success"][-1]))
            if on_episode:
                on_episode(results[-1])
    return results


def _episodes_in_worker(make_env: Callable[[], EnvBase], policy: TensorDictModuleBase, episodes: int, seed: int,
                        first: int) -> list[dict[str, float | int]]:
    torch.set_num_threads(1)
    env = make_env()
    try:
        return run_episodes(env, policy, episodes, seed, first)
    finally:
        env.close()


def _leave_ctrl_c_to_the_parent() -> None:
    # the pool's initializer: a terminal's Ctrl-C reaches the workers too; they stop at once and quietly, and the
    # parent reports it (an ignored one would keep the parent waiting for their blocks)
    signal.signal(signal.SIGINT, lambda *_: os._exit(130))


def split_episodes(env: EnvBase, make_env: Callable[[], EnvBase], policy: TensorDictModuleBase, episodes: int,
                   workers: int, seed: int = EVAL_SEED) -> list[dict[str, float | int]]:
    """`run_episodes(env, policy, episodes, seed)` on an unbatched env, its scenes shared out in consecutive blocks:
    this process plays the first block on `env`, `workers - 1` spawned ones the others, each on its own
    `make_env()` (a picklable function). The same scenes in the same order, so the same metrics."""
    blocks = np.array_split(np.arange(episodes), max(1, min(workers, episodes)))
    if len(blocks) <= 1:
        return run_episodes(env, policy, episodes, seed)
    # the workers get a CPU copy: pickling moves a module's tensors into shared memory, under the feet of this
    # process's own episodes
    shipped = copy.deepcopy(policy).to("cpu")
    with ProcessPoolExecutor(len(blocks) - 1, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_leave_ctrl_c_to_the_parent) as pool:
        others = [pool.submit(_episodes_in_worker, make_env, shipped, len(b), seed, int(b[0])) for b in blocks[1:]]
        mine = run_episodes(env, policy, len(blocks[0]), seed)
        return mine + [e for f in others for e in f.result()]


def _batched_episodes(env: EnvBase, policy: TensorDictModuleBase, episodes: int) -> list[dict[str, float]]:
    if env.batch_size.numel() != episodes:
        raise ValueError(f"a batched evaluation env plays one episode per scene: batch size {tuple(env.batch_size)} "
                         f"for {episodes} episodes; build it with batch_size={episodes}")
    # every scene's first episode ends by the time limit; the scenes reset after it are not counted
    horizon = int(getattr(env, "base_env", env).cfg.duration)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        nxt = env.rollout(horizon, policy, break_when_any_done=False)["next"]
    done = nxt["done"].reshape(episodes, -1)
    last = done.long().argmax(1)  # index of each scene's first done step
    first = torch.arange(done.shape[1]).unsqueeze(0) <= last.unsqueeze(1)

    def at_end(key):
        return nxt[key].reshape(episodes, -1).gather(1, last.unsqueeze(1)).squeeze(1).double()

    reward, speed = (nxt[k].reshape(episodes, -1).double() for k in ("reward", "speed"))
    returns, speeds = (reward * first).sum(1), (speed * first).sum(1) / (last + 1)
    ends = {k: at_end(k) for k in ("distance", "crashed", "arrived", "success")}
    return [episode_metrics(total_reward=returns[b], length=last[b] + 1, mean_speed=speeds[b],
                            **{k: v[b] for k, v in ends.items()}) for b in range(episodes)]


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


# -- checkpoints on tasks, and the source x target matrix ------------------------------------------------------
def checkpoint_policy(path: str | Path, task: str, episodes: int, backend: str = "highway", online: bool = False,
                      kernel: str = "auto") -> tuple[EnvBase, TensorDictModuleBase, dict[str, Any]]:
    """The network in checkpoint `path` as a greedy policy on an evaluation env of `task` in the env settings it
    was trained with (batched: `episodes` scenes at once, frame `kernel`): (env, policy, the network's record)."""
    env_cfg = checkpoint.load(path)["config"]["env"]
    size = {"batch_size": episodes, "kernel": kernel} if backend == "batched" else {}
    env = make_env(task, seed=EVAL_SEED, action=env_cfg["action"], backend=backend, **size,
                   **env_overrides_from(env_cfg))
    return env, *load_expert(path, env, env_cfg["action"], torch.device("cpu"), online)


def checkpoint_episodes(path: str | Path, task: str, episodes: int, backend: str = "highway", online: bool = False,
                        kernel: str = "auto", on_episode: OnEpisode | None = None
                        ) -> tuple[list[dict[str, float]], dict[str, Any]]:
    """Greedy episodes of the network in checkpoint `path` on `task`, in the env settings it was trained with, on
    `backend` (the batched one plays them all at once, with frame `kernel`), and the network's record; `online`: an
    `algo.average` run's online network instead of its average; `on_episode`: as `run_episodes`'."""
    env, policy, record = checkpoint_policy(path, task, episodes, backend, online, kernel)
    results = run_episodes(env, policy, episodes, on_episode=on_episode)
    env.close()
    return results, record


def evaluate_checkpoint(path: str | Path, task: str, episodes: int, online: bool = False, backend: str = "highway",
                        on_episode: OnEpisode | None = None) -> dict[str, Any]:
    """Greedy metrics of the network in checkpoint `path` on `task` (same env settings it was trained with)."""
    results, record = checkpoint_episodes(path, task, episodes, backend, online, on_episode=on_episode)
    return {"checkpoint": str(path), "trained_on": record["task"], "algo": record["algo"], "task": task,
            "backend": backend, "weights": "online" if online else "saved", **summarize(results)}


def build_matrix(runs_dir: str | Path, episodes: int, progress: Callable[[str], None] | None = None,
                 on_episode: OnEpisode | None = None) -> list[dict[str, Any]]:
    """Zero-shot (each source's expert on every target) and transfer-trained (each transfer run on its target)
    cells, for every algo that has runs under `runs_dir`; `progress` is told each cell as it is done, `on_episode`
    each episode."""

    runs_dir = Path(runs_dir)
    cells = []
    metas = [(p.parent, read_run(p.parent)) for p in run_files(runs_dir)]
    metas = [(d, m) for d, m in metas if m and m.get("status") == "finished"]
    for algo in sorted({m["algo"] for _, m in metas}):
        for source in TASKS:
            try:
                expert = find_expert(runs_dir, source, algo)
            except ExpertError:
                continue
            for target in TASKS:
                cells.append({"mode": "zero_shot", "source": source,
                              **evaluate_checkpoint(expert, target, episodes, on_episode=on_episode)})
                if progress:
                    progress(f"zero-shot {algo} {source} -> {target}: success {cells[-1]['success_rate']:.2f}")
        for run_dir, meta in metas:
            source = (meta.get("transfer") or {}).get("source")
            if meta["algo"] == algo and source:
                cells.append({"mode": "transfer", "source": source,
                              **evaluate_checkpoint(run_dir / "checkpoints" / "best.pt", meta["task"], episodes,
                                                      on_episode=on_episode)})
                if progress:
                    progress(f"transfer {run_dir.name}: success {cells[-1]['success_rate']:.2f}")
    return cells
