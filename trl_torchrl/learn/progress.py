"""What a training run shows on the console: its progress bar (budget in episodes or env steps, recent return /
success in its postfix) and its evaluations' lines."""

from __future__ import annotations

import sys
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
from tqdm import tqdm


class Progress:
    def __init__(self, budget: int, done: int, by_frames: bool, enabled: bool) -> None:
        self.by_frames = by_frames
        # leave=False: the bar goes when the run ends, and the runs' "finished" lines are the last word
        self.bar = tqdm(total=budget, initial=done, unit="step" if by_frames else "ep", disable=not enabled,
                        dynamic_ncols=True, file=sys.stderr, leave=False)
        self.recent: deque = deque(maxlen=50)

    def episode(self, row: dict[str, Any]) -> None:
        self.recent.append((row["return"], row["success"]))
        if not self.by_frames:
            self.bar.update(1)

    def batch(self, frames: int, sps: float, eps: float, ended: bool) -> None:
        """Once per collector batch: a batched env finishes several episodes per step."""
        if self.recent and ended:
            self.bar.set_postfix(sps=f"{sps:.1f}", ret=f"{np.mean([r for r, _ in self.recent]):.2f}",
                                 succ=f"{np.mean([s for _, s in self.recent]):.2f}", eps=f"{eps:.2f}", refresh=False)
        if self.by_frames:
            self.bar.update(frames)

    def write(self, text: str) -> None:
        self.bar.write(text)

    def close(self) -> None:
        self.bar.close()


def eval_line(episodes: int, m: dict[str, Any]) -> str:
    return (f"episode {episodes}: eval success {m['success_rate']:.2f} collision {m['collision_rate']:.2f} "
            f"return {m['return']:.2f}")


class EvalLines:
    """The evaluation lines of a job of `members` seeds: one member's own line (`seed S episode E: ...`); for
    several, one line per evaluation point once every member has been evaluated there, with the members' mean
    and range (ten seeds would write ten lines at each point). `flush()` writes the points some members never
    reached (a budget in env steps ends members at different episode counts)."""

    def __init__(self, write: Callable[[str], None], members: int) -> None:
        self.write, self.members, self.pending = write, members, {}

    def add(self, seed: int, episodes: int, metrics: dict[str, Any]) -> None:
        if self.members == 1:
            self.write(f"seed {seed} " + eval_line(episodes, metrics))
            return
        point = self.pending.setdefault(episodes, [])
        point.append(metrics)
        if len(point) == self.members:
            self.write(self._line(episodes, self.pending.pop(episodes)))

    def flush(self) -> None:
        for episodes in sorted(self.pending):
            self.write(self._line(episodes, self.pending[episodes]))
        self.pending = {}

    def _line(self, episodes: int, point: list[dict[str, Any]]) -> str:
        def spread(key: str) -> str:
            values = [m[key] for m in point]
            return f"{np.mean(values):.2f} ({min(values):.2f}-{max(values):.2f})"

        seeds = f"{len(point)} seeds" if len(point) == self.members else f"{len(point)} of the {self.members} seeds"
        return (f"episode {episodes}: eval success {spread('success_rate')} collision {spread('collision_rate')} "
                f"return {spread('return')}: mean (range) of {seeds}")
