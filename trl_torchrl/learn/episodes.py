"""Episode accounting: collector batches in, one episodes.csv row per finished episode out."""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterator
from typing import Any

import numpy as np
from tensordict import TensorDictBase
from torchrl.record.loggers import Logger

from trl_torchrl.evaluation import episode_metrics
from trl_torchrl.modules import RULES


def _new_episode() -> dict[str, Any]:
    """An episode's accumulators before its first step."""
    return {"speed": 0.0, "rules": np.zeros(3)}


class EpisodeTracker:
    """Accumulates each trajectory's speed and rule counts over collector batches (by the collector's `traj_ids`),
    and the TD loss / max-Q of the updates since an episode last ended; yields a row when an episode finishes: its
    `episode_metrics` (the record evaluations keep) and the training's own columns."""

    def __init__(self, wall_time: float = 0.0) -> None:
        self._acc: dict[int, dict] = defaultdict(_new_episode)
        self._updates: dict[str, list[float]] = {"loss": [], "max_q": []}
        self._t0, self._wall0 = time.perf_counter(), wall_time

    def wall_time(self) -> float:
        """Training wall time, including the time before a resume."""
        return self._wall0 + time.perf_counter() - self._t0

    def state_dict(self, traj_ids: list[int]) -> dict[str, Any]:
        """The episodes in flight on the scenes whose trajectories are `traj_ids` (in that order), and the updates
        since an episode last ended: what a resumed run needs to finish those episodes' rows as this run would."""
        acc = [self._acc.get(t) or _new_episode() for t in traj_ids]
        return {"speed": [a["speed"] for a in acc], "rules": [a["rules"].tolist() for a in acc],
                "updates": {k: list(v) for k, v in self._updates.items()}}

    def load_state_dict(self, state: dict[str, Any], traj_ids: list[int]) -> None:
        """`state_dict`'s episodes, now on the trajectories `traj_ids` (a resumed collector numbers them anew)."""
        for t, speed, rules in zip(traj_ids, state["speed"], state["rules"], strict=True):
            self._acc[t] = {"speed": speed, "rules": np.array(rules)}
        self._updates = {k: list(v) for k, v in state["updates"].items()}

    def add_updates(self, losses: list[float], max_qs: list[float]) -> None:
        self._updates["loss"] += losses
        self._updates["max_q"] += max_qs

    def finished(self, data: TensorDictBase, counters: dict[str, Any], exploration) -> Iterator[dict[str, Any]]:
        """The rows of the episodes that end in `data` (a flat batch of transitions), numbering them from
        `counters["episodes"]`, which it advances. The updates since the last finished episode are shared by the
        episodes ending in this batch."""
        nxt = data["next"]
        done = nxt["done"].view(-1)
        if done.any():
            means = {k: float(np.mean(v)) if v else float("nan") for k, v in self._updates.items()}
            self._updates = {"loss": [], "max_q": []}
        for w, traj in enumerate(data["collector", "traj_ids"].view(-1).tolist()):
            acc = self._acc[traj]
            acc["speed"] += float(nxt["speed"][w])
            acc["rules"][int(data["transfer_rule"][w])] += 1
            if not done[w]:
                continue
            counters["episodes"] += 1
            length = int(nxt["step_count"][w])
            episode = self._acc.pop(traj)
            rules = episode["rules"] / max(episode["rules"].sum(), 1)
            metrics = episode_metrics(total_reward=nxt["episode_reward"][w], length=length,
                                      mean_speed=episode["speed"] / length, distance=nxt["distance"][w],
                                      crashed=nxt["crashed"][w], arrived=nxt["arrived"][w], success=nxt["success"][w])
            yield {"episode": counters["episodes"], "frames": counters["frames"], **metrics, "epsilon": exploration.eps,
                   "p_expert": exploration.p_expert, **{f"frac_{RULES[k]}": float(rules[k]) for k in RULES},
                   "td_loss": means["loss"], "max_q": means["max_q"], "wall_time": self.wall_time()}


def log_episode(logger: Logger, row: dict[str, Any], step: int) -> None:
    """train/<field> for every field of the row (frames is the step), in one call: one W&B history row."""
    logger.log_metrics({f"train/{k}": v for k, v in row.items() if k != "frames"}, step=step)


class Speed:
    """time/env_steps_per_s and time/updates_per_s since the run (or its resume) started: the training's own
    throughput, so less the first batch collected and the first update call, which hold one-off costs (the batched
    simulator's kernel compiling on a cold cache, about a minute; a compiled update tracing), and less the
    evaluations (`left_out`: with a video or in highway-env they take longer than the training between them)."""

    def __init__(self) -> None:
        self._t0: float | None = None
        self._frames0 = 0
        self._left_out: float | None = None  # seconds of the first update call, off the steps' clock too
        self._updates, self._update_seconds = 0, 0.0
        self._elsewhere = 0.0

    def collected(self, frames: int) -> None:
        """After each batch is in (the first starts the clock)."""
        if self._t0 is None:
            self._t0, self._frames0 = time.perf_counter(), frames

    def left_out(self, seconds: float) -> None:
        """Seconds spent on something else than training (an evaluation), off the steps' clock."""
        self._elsewhere += seconds

    def updated(self, seconds: float, updates: int) -> None:
        """After each call of the update: its duration and how many updates it made."""
        if self._left_out is None:
            self._left_out = seconds
        else:
            self._update_seconds += seconds
            self._updates += updates

    def env_steps_per_s(self, frames: int) -> float:
        """0 until a batch after the first is in."""
        if self._t0 is None or frames == self._frames0:
            return 0.0
        spent = time.perf_counter() - self._t0 - (self._left_out or 0.0) - self._elsewhere
        return (frames - self._frames0) / max(spent, 1e-9)

    def log(self, logger: Logger, frames: int) -> float:
        """Log the rates measured so far (none yet in the first batch); returns env steps/s for the progress bar."""
        sps = self.env_steps_per_s(frames)
        rates = {"time/env_steps_per_s": sps} if sps > 0 else {}
        if self._update_seconds > 0:
            rates["time/updates_per_s"] = self._updates / self._update_seconds
        if rates:
            logger.log_metrics(rates, step=frames)
        return sps
