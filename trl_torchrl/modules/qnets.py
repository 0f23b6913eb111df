"""Q-networks as TensorDict modules: an MLP (DQN) and the dueling architecture (eqs. 10-12).

Both read `observation` and write `action_value`; the dueling net also writes `state_value` (V) and `advantage`
(A, mean-subtracted), so both can be read off the tensordict and logged. `QValueModule` then writes the greedy
`action` (eq. 12) and `chosen_action_value`.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch
import torch.nn.functional as F
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import MLP, QValueModule

ALGOS = ("dqn", "dueling")
ENCODERS = ("mlp", "attention", "pair_attention")
ATTENTION_ENCODERS = ("attention", "pair_attention")
# The algo keys that shape only the attention encoders (an MLP ignores them).
ATTENTION_KEYS = ("embed", "heads", "fourier", "out_layers", "interactions")


def net_config(algo_cfg: Mapping) -> dict[str, Any]:
    """`make_qnet`'s keyword arguments read off an algo config (a run's, or an older checkpoint's: a key it predates
    takes `make_qnet`'s default, the network it was built with)."""
    net = {k: algo_cfg.get(k, default) for k, default in net_defaults().items()}
    return {"algo": algo_cfg["name"], **net, "num_cells": list(net["num_cells"])}


def net_defaults() -> dict[str, Any]:
    """`make_qnet`'s defaults for the network's shape (its signature is their one place)."""
    return {k: p.default for k, p in inspect.signature(make_qnet).parameters.items() if p.default is not p.empty}


def attention_only(net: Mapping) -> list[str]:
    """The attention-only keys that `net` (an algo config, or `make_qnet`'s arguments) sets away from their
    defaults: an MLP would ignore them."""
    defaults = net_defaults()
    return [k for k in ATTENTION_KEYS if net[k] != defaults[k]]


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


def fourier_rows(rows: torch.Tensor, frequencies: int) -> torch.Tensor:
    """[..., vehicles, f] -> [..., vehicles, f + 2 k (f - 1)]: each feature but presence (column 0) followed by
    sin and cos of pi 2^i times it, i < k (Fourier features, Tancik et al., 2020): on features scaled to [-1, 1],
    a gap accepted or refused turns on metres and fractions of a second, which the octaves spell out."""
    if not frequencies:
        return rows
    scales = math.pi * 2.0 ** torch.arange(frequencies, dtype=rows.dtype, device=rows.device)
    angles = (rows[..., 1:, None] * scales).flatten(-2)  # [..., vehicles, (f - 1) k]
    return torch.cat([rows, torch.sin(angles), torch.cos(angles)], -1)


def fourier_octaves(embed_in: int, n_features: int, pair: bool) -> int:
    """The `fourier` an attention encoder was built with, from its row MLP's input width (`embed.0`)."""
    return (embed_in // (2 if pair else 1) - n_features) // (2 * (n_features - 1))


def absent_rows(obs: torch.Tensor) -> torch.Tensor:
    """[..., vehicles, f] -> [..., vehicles] bool: the rows no vehicle fills (presence, feature 0, below 0.5); the
    ego's row (0) is always there."""
    absent = obs[..., 0] < 0.5
    return torch.cat([torch.zeros_like(absent[..., :1]), absent[..., 1:]], -1)


def with_ego(rows: torch.Tensor) -> torch.Tensor:
    """[..., vehicles, f] -> [..., vehicles, 2f]: every row followed by the ego's (row 0)."""
    return torch.cat([rows, rows[..., :1, :].expand_as(rows)], -1)


def interaction(x: torch.Tensor, absent: torch.Tensor, qkv_weight: torch.Tensor, qkv_bias: torch.Tensor,
                out_weight: torch.Tensor, out_bias: torch.Tensor, heads: int) -> torch.Tensor:
    """[..., vehicles, E] -> the same: every row attends over the rows of the vehicles present (`absent` [...,
    vehicles] masks the others as keys), x + ReLU(out(mixed)). One function for the module and the stacked learner."""
    d = x.shape[-1] // heads
    q, k, v = F.linear(x, qkv_weight, qkv_bias).unflatten(-1, (3, heads, d)).unbind(-3)  # [..., n, H, d] each
    scores = torch.einsum("...ihd,...jhd->...hij", q, k) / math.sqrt(d)
    weights = torch.softmax(scores.masked_fill(absent[..., None, None, :], float("-inf")), -1)
    mixed = torch.einsum("...hij,...jhd->...ihd", weights, v).flatten(-2)
    return x + torch.relu(F.linear(mixed, out_weight, out_bias))


class Interaction(nn.Module):
    """One `interaction` layer's parameters: every vehicle's embedding updated by what it attends to in the others
    (who is about to yield to whom), before the ego's attention reads them."""

    def __init__(self, embed: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(embed, 3 * embed)
        self.out = nn.Linear(embed, embed)

    def forward(self, x: torch.Tensor, absent: torch.Tensor) -> torch.Tensor:
        return interaction(x, absent, self.qkv.weight, self.qkv.bias, self.out.weight, self.out.bias, self.heads)


class EgoAttention(nn.Module):
    """Ego-attention encoder (after Leurent & Mercat, "Social attention for autonomous decision-making in dense
    traffic", 2019): every vehicle row is embedded by a shared MLP, and the ego's embedding attends over the rows of
    the vehicles present (feature 0 is `presence`). Unlike a flat MLP it does not depend on which row a vehicle lands
    in, and the observation sorts vehicles by distance, so rows swap vehicles as traffic moves.
    [..., vehicles, features] -> [..., out_features].

    `pair=True` embeds each row together with the ego's row ([row, ego] -> MLP), so that what a vehicle contributes
    can depend on how it stands to the ego (closing in on the ego's path or not), not only on where the attention
    looks; otherwise each row is embedded alone and the ego meets the others only in the attention's scores.
    `fourier=k` feeds the rows through `fourier_rows` first; `interactions` `Interaction` layers let the vehicles'
    embeddings attend over each other before the ego's attention; `out_layers` is the number of ReLU layers (width
    `out_features`) after it."""

    def __init__(self, n_features: int, out_features: int, embed: int = 64, heads: int = 2,
                 pair: bool = False, fourier: int = 0, out_layers: int = 1, interactions: int = 0) -> None:
        super().__init__()
        self.pair, self.fourier = pair, fourier
        rows = n_features + 2 * fourier * (n_features - 1)
        self.embed = MLP(in_features=rows * (2 if pair else 1), out_features=embed, num_cells=[embed],
                         activation_class=nn.ReLU, activate_last_layer=True)
        self.interactions = nn.ModuleList(Interaction(embed, heads) for _ in range(interactions))
        self.attention = nn.MultiheadAttention(embed, heads, batch_first=True)
        widths = [embed] + [out_features] * out_layers
        self.out = nn.Sequential(*(m for a, b in zip(widths, widths[1:]) for m in (nn.Linear(a, b), nn.ReLU())))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        lead, (n, f) = obs.shape[:-2], obs.shape[-2:]
        x = obs.reshape(-1, n, f)
        rows = fourier_rows(x, self.fourier)
        e = self.embed(with_ego(rows) if self.pair else rows)
        absent = absent_rows(x)
        for layer in self.interactions:
            e = layer(e, absent)
        mixed, _ = self.attention(e[:, :1], e, e, key_padding_mask=absent, need_weights=False)
        return self.out(mixed[:, 0] + e[:, 0]).reshape(*lead, -1)


def make_qnet(algo: str, obs_shape: Sequence[int], n_actions: int, num_cells: Sequence[int] = (128, 128),
              encoder: str = "mlp", embed: int = 64, heads: int = 2, fourier: int = 0,
              out_layers: int = 1, interactions: int = 0) -> TensorDictSequential:
    """The Q-network for `algo` ("dqn" or "dueling"): `observation` -> `action_value` (+ `state_value`, `advantage`).

    `encoder` turns the [vehicles, features] observation into `hidden`: "mlp" (flattened, hidden layers
    `num_cells`; the paper's network), "attention" (`EgoAttention` with `num_cells[-1]` outputs, rows embedded in
    `embed` features, `heads` attention heads, `fourier` frequencies, `interactions` layers of the vehicles attending
    over each other, `out_layers` layers after the attention) or
    "pair_attention" (the same, each row embedded with the ego's)."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}: valid algos are {', '.join(ALGOS)}")
    if encoder not in ENCODERS:
        raise ValueError(f"unknown encoder {encoder!r}: valid encoders are {', '.join(ENCODERS)}")
    if not num_cells:
        raise ValueError("num_cells needs at least one hidden layer")
    hidden = num_cells[-1]
    if encoder in ATTENTION_ENCODERS and embed % heads:
        raise ValueError(f"the attention's embedding ({embed}) must split evenly over its {heads} heads")
    ignored = attention_only({"embed": embed, "heads": heads, "fourier": fourier, "out_layers": out_layers,
                              "interactions": interactions})
    if encoder == "mlp" and ignored:
        raise ValueError(f"{', '.join(ignored)} shape the attention encoders: use encoder='attention', or leave them "
                         "at their defaults")
    body = (_trunk(obs_shape, num_cells) if encoder == "mlp" else
            EgoAttention(int(obs_shape[-1]), hidden, embed=embed, heads=heads, pair=encoder == "pair_attention",
                         fourier=fourier, out_layers=out_layers, interactions=interactions))
    trunk = TensorDictModule(body, in_keys=["observation"], out_keys=["hidden"])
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
