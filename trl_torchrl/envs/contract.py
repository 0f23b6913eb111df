"""The env contract both TorchRL backends keep: the same specs, keys and dtypes, so that a policy, a collector or a
metric written for one backend's env runs on the other's.

Per scene: `observation` float32 [vehicles, features]; the extra keys `INFO_KEYS` (the paper's Figs. 5-7 and 10),
each [1]; `reward` float32 [1]; `done` / `terminated` / `truncated` bool [1]; the action an int64 index. A batched
env puts its batch shape in front of each.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDict
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

# Keys written under "next" besides observation / reward / done flags, with their dtypes.
INFO_DTYPES: dict[str, torch.dtype] = {"crashed": torch.bool, "arrived": torch.bool, "success": torch.bool,
                                       "speed": torch.float32, "distance": torch.float32}
INFO_KEYS: tuple[str, ...] = tuple(INFO_DTYPES)
DONE_KEYS: tuple[str, ...] = ("done", "terminated", "truncated")


def is_whole(value: Any, minimum: int) -> bool:
    """Whether `value` is a whole number (Python's or numpy's, not a bool) of at least `minimum`."""
    return not isinstance(value, bool) and isinstance(value, numbers.Integral) and value >= minimum


def check_seed(seed: Any) -> None:
    if seed is not None and not is_whole(seed, 0):
        raise ValueError(f"seed must be None or a whole number >= 0, got {seed!r}")


def check_construction(seed: Any, device: Any) -> None:
    """What every backend's env takes alike, checked before it builds anything: a ValueError naming the fix."""
    check_seed(seed)
    try:
        kind = torch.device(device).type
    except (RuntimeError, TypeError):
        raise ValueError(f"device={device!r} is not a torch device: pass 'cpu' or 'cuda[:index]'") from None
    if kind == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device={str(device)!r}, but this torch sees no CUDA GPU: pass device='cpu', or install "
                         "a CUDA build of torch on a machine with one")
    if kind not in ("cpu", "cuda"):
        raise ValueError(f"device={str(device)!r}: these envs run on 'cpu' or 'cuda[:index]'")


class IntersectionContract(EnvBase):
    """Base of both backends' TorchRL envs: `_set_specs` declares the contract's specs for the env's batch size,
    `_output` builds a reset or step output from per-scene values."""

    batch_locked = True

    def _set_specs(self, obs_shape: Sequence[int], n_actions: int) -> None:
        batch, dev = tuple(self.batch_size), self.device
        scalar = (*batch, 1)

        def flag() -> Categorical:
            return Categorical(2, scalar, dtype=torch.bool, device=dev)

        self.observation_spec = Composite(
            observation=Unbounded((*batch, *obs_shape), dtype=torch.float32, device=dev),
            **{k: flag() if dtype == torch.bool else Unbounded(scalar, dtype=dtype, device=dev)
               for k, dtype in INFO_DTYPES.items()},
            shape=batch,
        )
        self.action_spec = Categorical(n_actions, shape=batch, dtype=torch.int64, device=dev)
        self.reward_spec = Unbounded(scalar, dtype=torch.float32, device=dev)
        self.done_spec = Composite({k: flag() for k in DONE_KEYS}, shape=batch)

    def _output(self, observation: Any, info: Mapping[str, Any], *, done: Any, terminated: Any, truncated: Any,
                reward: Any = None) -> TensorDict:
        """The output tensordict: `observation` [*batch, vehicles, features]; every other value (the `INFO_KEYS` of
        `info`, the flags, `reward` on steps) of shape [*batch], as tensors, numpy or Python scalars; each gets
        its trailing dim of 1 and its dtype here."""
        dev = self.device

        def column(value: Any, dtype: torch.dtype) -> torch.Tensor:
            return torch.as_tensor(value, device=dev).to(dtype).unsqueeze(-1)

        data = {"observation": torch.as_tensor(observation, device=dev).to(torch.float32)}
        data.update({k: column(info[k], dtype) for k, dtype in INFO_DTYPES.items()})
        data.update({k: column(v, torch.bool) for k, v in zip(DONE_KEYS, (done, terminated, truncated))})
        if reward is not None:
            data["reward"] = column(reward, torch.float32)
        return TensorDict(data, batch_size=self.batch_size, device=dev)
