"""Q-networks as TensorDict modules: an MLP (DQN) and the dueling architecture (eqs. 10-12).

Both read `observation` and write `action_value`; the dueling net also writes `state_value` (V) and `advantage`
(A, mean-subtracted), so both can be read off the tensordict and logged. `QValueModule` then writes the greedy
`action` (eq. 12) and `chosen_action_value`.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import MLP, QValueModule

ALGOS = ("dqn", "dueling")


class DuelingCombine(nn.Module):
    """Q = V + (A - mean_a A) (eq. 11); the mean subtraction makes V and A identifiable."""

    def forward(self, state_value: torch.Tensor, advantage: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        advantage = advantage - advantage.mean(dim=-1, keepdim=True)
        return state_value + advantage, advantage


def _trunk(obs_shape: Sequence[int], num_cells: Sequence[int]) -> nn.Module:
    # Observations are [vehicles, features]: flatten them for the MLP.
    return nn.Sequential(
        nn.Flatten(-len(obs_shape)),
        MLP(in_features=int(torch.Size(obs_shape).numel()), out_features=num_cells[-1], num_cells=list(num_cells[:-1]),
            activation_class=nn.ReLU, activate_last_layer=True),
    )


def make_qnet(algo: str, obs_shape: Sequence[int], n_actions: int, num_cells: Sequence[int] = (128, 128)
              ) -> TensorDictSequential:
    """The Q-network for `algo` ("dqn" or "dueling"): `observation` -> `action_value` (+ `state_value`, `advantage`)."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}: valid algos are {', '.join(ALGOS)}")
    if not num_cells:
        raise ValueError("num_cells needs at least one hidden layer")
    hidden = num_cells[-1]
    trunk = TensorDictModule(_trunk(obs_shape, num_cells), in_keys=["observation"], out_keys=["hidden"])
    if algo == "dqn":
        head = TensorDictModule(nn.Linear(hidden, n_actions), in_keys=["hidden"], out_keys=["action_value"])
        return TensorDictSequential(trunk, head)
    value = TensorDictModule(nn.Linear(hidden, 1), in_keys=["hidden"], out_keys=["state_value"])
    advantage = TensorDictModule(nn.Linear(hidden, n_actions), in_keys=["hidden"], out_keys=["advantage"])
    combine = TensorDictModule(DuelingCombine(), in_keys=["state_value", "advantage"],
                               out_keys=["action_value", "advantage"])
    return TensorDictSequential(trunk, value, advantage, combine)


def make_greedy_policy(qnet: TensorDictSequential, action_spec: TensorSpec) -> TensorDictSequential:
    """`qnet` followed by the argmax over `action_value` (eq. 6 / 12): the value network DQNLoss expects."""
    return TensorDictSequential(qnet, QValueModule(spec=action_spec, action_space="categorical"))
