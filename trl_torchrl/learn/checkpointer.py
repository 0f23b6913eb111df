"""checkpoints/last.pt: each component's state_dict under its name, with the counters and the RNG state."""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torchrl.data import ReplayBuffer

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
        checkpoint.save(self.path, {**self.fixed, **{k: state(c) for k, c in self.components.items()}, **extra})

    def restore(self, ckpt: dict[str, Any]) -> None:
        for name, component in self.components.items():
            load_state(component, ckpt[name])


def state(component: Any) -> dict[str, Any]:
    """`component.state_dict()`; of a replay buffer not yet full, only its stored rows: TorchRL's state holds the
    whole capacity, zeros included, which every early checkpoint of a large buffer would otherwise carry."""
    if isinstance(component, ReplayBuffer) and len(component) < component.storage.max_size:
        n = len(component)  # a copy of the rows: a view would save the storage it views, all of it
        return {"rows": component.storage[:n].clone() if n else None}
    return component.state_dict()


def load_state(component: Any, saved: dict[str, Any]) -> None:
    if "rows" not in saved:
        return component.load_state_dict(saved)
    if saved["rows"] is not None:  # written in order from the start, so the writer's cursor lands where it was
        component.extend(saved["rows"])
