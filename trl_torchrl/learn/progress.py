"""The progress bar of a training run: budget in episodes or env steps, recent return / success in its postfix."""

from __future__ import annotations

import sys
from collections import deque
from typing import Any

import numpy as np
from tqdm import tqdm


class Progress:
    def __init__(self, budget: int, done: int, by_frames: bool, enabled: bool) -> None:
        self.by_frames = by_frames
        self.bar = tqdm(total=budget, initial=done, unit="step" if by_frames else "ep", disable=not enabled,
                        dynamic_ncols=True, file=sys.stderr)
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
