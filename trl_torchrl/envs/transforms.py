"""TorchRL transforms shared by both backends."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform


class TimeLeft(Transform):
    """Appends the fraction of the episode still to run, 1 - step_count / horizon, to the observation as one more
    feature column: the ego row (row 0) carries it, the other vehicles' rows carry 0.

    The paper's observation does not show the clock, so a 15 s time-out is invisible to the agent and waiting looks
    free. With the clock in view the time-out is part of the state. Place it after `StepCounter`.
    """

    def __init__(self, horizon: int) -> None:
        super().__init__(in_keys=["observation", "step_count"], out_keys=["observation"])
        if horizon < 1:
            raise ValueError(f"TimeLeft needs a horizon of at least one step, got {horizon}")
        self.horizon = int(horizon)

    def _with_time(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs, count = tensordict.get("observation"), tensordict.get("step_count")
        column = torch.zeros_like(obs[..., :1])
        left = (1.0 - count.to(obs.dtype) / self.horizon).clamp(0.0, 1.0)  # step_count: [..., 1]
        column[..., 0, 0] = left[..., 0]
        return tensordict.set("observation", torch.cat([obs, column], dim=-1))

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._with_time(next_tensordict)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._with_time(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        spec = observation_spec["observation"]
        shape = (*spec.shape[:-1], spec.shape[-1] + 1)
        observation_spec["observation"] = Unbounded(shape, dtype=spec.dtype, device=spec.device)
        return observation_spec
