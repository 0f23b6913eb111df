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


class VelocityChange(Transform):
    """Appends each vehicle's change of velocity since the previous decision, (dvx, dvy) in the observation's
    normalised units, as two more feature columns: the history of the observation's own v_x, v_y.

    A single frame shows where the other vehicles are and how fast they go, not whether they brake (yield) or
    turn; two frames do. Rows are sorted by distance, so a row may hold another vehicle than a decision before: each
    present vehicle is matched to the previous frame's present vehicle whose position p' and velocity v' best
    explain its own p, v over one decision, p - p' = dt (v + v') / 2, within `radius`; a vehicle without a match
    (new in view) and every row at reset get 0. Reads the previous frame from the observation at time t, so it keeps
    no state of its own. Place it first, on the raw [presence, x, y, vx, vy] rows.
    """

    def __init__(self, step: tuple[float, float], radius: float) -> None:
        super().__init__(in_keys=["observation"], out_keys=["observation"])
        if radius <= 0:
            raise ValueError(f"VelocityChange needs a positive matching radius, got {radius}")
        self.register_buffer("_step_scale", torch.tensor(step, dtype=torch.float32))  # position per velocity, 1 step
        self.radius = float(radius)

    RAW = 5  # presence, x, y, vx, vy

    def _delta(self, prev: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        lead, n = obs.shape[:-2], obs.shape[-2]
        prev, obs = prev.reshape(-1, n, self.RAW), obs.reshape(-1, n, self.RAW)
        half = self._step_scale.to(prev) / 2
        # p_now - p_before = dt * (v_before + v_now) / 2 for a vehicle that brakes or turns steadily
        dist = torch.cdist(obs[..., 1:3] - half * obs[..., 3:5], prev[..., 1:3] + half * prev[..., 3:5])
        dist = dist.masked_fill(prev[..., None, :, 0] < 0.5, float("inf"))
        nearest, index = dist.min(-1)
        before = torch.gather(prev[..., 3:5], 1, index[..., None].expand(-1, -1, 2))
        matched = (nearest <= self.radius) & (obs[..., 0] > 0.5)
        return ((obs[..., 3:5] - before) * matched[..., None]).reshape(*lead, n, 2)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        obs = next_tensordict.get("observation")
        delta = self._delta(tensordict.get("observation")[..., : self.RAW], obs)
        return next_tensordict.set("observation", torch.cat([obs, delta], dim=-1))

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        # TorchRL keeps the running scenes' observation through a partial reset (the reset mask), so zeros for all
        obs = tensordict_reset.get("observation")
        return tensordict_reset.set("observation", torch.cat([obs, torch.zeros_like(obs[..., :2])], dim=-1))

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        spec = observation_spec["observation"]
        shape = (*spec.shape[:-1], spec.shape[-1] + 2)
        observation_spec["observation"] = Unbounded(shape, dtype=spec.dtype, device=spec.device)
        return observation_spec
