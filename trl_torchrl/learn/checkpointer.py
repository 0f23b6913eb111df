"""checkpoints/last.pt: each component's state_dict under its name, with the counters and the RNG state."""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from trl_torchrl import checkpoint


def rng_state() -> dict[str, Any]:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


class Checkpointer:
    """`save(**extra)` writes `{name: component.state_dict()}` for every component, the `fixed` entries and `extra`;
    `restore(ckpt)` loads each component's state back (the caller restores counters and RNG where it must)."""

    def __init__(self, path: Path, components: dict[str, Any], **fixed: Any) -> None:
        self.path, self.components, self.fixed = Path(path), components, fixed

    def save(self, **extra: Any) -> None:
        checkpoint.save(self.path, {**self.fixed, **{k: c.state_dict() for k, c in self.components.items()},
                                    **extra})

    def restore(self, ckpt: dict[str, Any]) -> None:
        for name, component in self.components.items():
            component.load_state_dict(ckpt[name])
