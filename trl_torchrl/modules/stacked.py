"""K Q-networks of one architecture as stacked parameters, and a functional forward to vmap over them.

`stack_qnets` stacks the parameters of K `make_qnet` networks (`torch.func.stack_module_state`): each tensor gains a
leading member dimension. `functional_qnet(algo, encoder, heads)` returns `f(params, observation) -> action_value` for
ONE member's parameters (the same names as the module's), written in plain tensor ops so that `torch.vmap` maps it
over members and `torch.compile` fuses it. It computes the function `make_qnet` computes; the ego attention is
rewritten algebraically (one query, so the key and value projections fold into the query and the weighted sum), which
cuts its cost without changing the result beyond float rounding.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import partial

import torch
import torch.nn.functional as F
from torch.func import stack_module_state

from trl_torchrl.modules.qnets import absent_rows, fourier_octaves, fourier_rows, interaction, with_ego

Params = dict[str, torch.Tensor]

TRUNK, HEAD1, HEAD2 = "module.0.module.", "module.1.module.", "module.2.module."


def stack_qnets(qnets: Sequence[torch.nn.Module]) -> Params:
    """The members' parameters stacked along a new leading dimension (detached copies)."""
    params, _buffers = stack_module_state(list(qnets))
    return {k: v.detach().clone() for k, v in params.items()}


def member_state(params: Params, k: int) -> Params:
    """Member k's parameters, as `qnet.load_state_dict` takes them."""
    return {name: p[k].detach().clone() for name, p in params.items()}


def _linear(params: Params, prefix: str, x: torch.Tensor) -> torch.Tensor:
    return F.linear(x, params[prefix + "weight"], params[prefix + "bias"])


def _mlp_trunk(params: Params, obs: torch.Tensor) -> torch.Tensor:
    x = obs.flatten(-2)
    i = 0
    while f"{TRUNK}1.{i}.weight" in params:  # Flatten, then MLP(Linear, ReLU, ...) with activate_last_layer
        x = torch.relu(_linear(params, f"{TRUNK}1.{i}.", x))
        i += 2
    return x


def _attention_trunk(params: Params, obs: torch.Tensor, heads: int, pair: bool = False) -> torch.Tensor:
    # EgoAttention: e = embed(rows) (rows with the ego's row appended if pair), then its interaction layers; the
    # ego's embedding attends over the present rows (nn.MultiheadAttention); out(mixed + e_ego).
    rows = fourier_rows(obs, fourier_octaves(params[f"{TRUNK}embed.0.weight"].shape[-1], obs.shape[-1], pair))
    e = torch.relu(_linear(params, f"{TRUNK}embed.0.", with_ego(rows) if pair else rows))
    e = torch.relu(_linear(params, f"{TRUNK}embed.2.", e))  # [..., n, E]
    absent = absent_rows(obs)
    i = 0
    while (p := f"{TRUNK}interactions.{i}.") + "qkv.weight" in params:
        e = interaction(e, absent, params[p + "qkv.weight"], params[p + "qkv.bias"], params[p + "out.weight"],
                        params[p + "out.bias"], heads)
        i += 1
    w, b = params[f"{TRUNK}attention.in_proj_weight"], params[f"{TRUNK}attention.in_proj_bias"]
    dim = e.shape[-1]
    d = dim // heads
    wq, wk, wv = w[:dim], w[dim:2 * dim], w[2 * dim:]
    bq, bv = b[:dim], b[2 * dim:]
    q = F.linear(e[..., 0, :], wq, bq).unflatten(-1, (heads, d))  # [..., H, d]
    # q . (Wk e_j + bk) = (Wk^T q) . e_j + q . bk, and the last term is the same for every j: softmax drops it.
    # One head at a time, as products and sums over the rows: these fuse, where a batched matmul would run one
    # tiny product per sample.
    u = torch.einsum("...hd,hde->...he", q, wk.unflatten(0, (heads, d))) / math.sqrt(d)  # [..., H, E]
    mixed_rows = []
    for h in range(heads):
        scores = (e * u[..., h:h + 1, :]).sum(-1).masked_fill(absent, float("-inf"))  # [..., n]
        weights = torch.softmax(scores, -1)
        # sum_j a_j (Wv e_j + bv) = Wv (sum_j a_j e_j) + bv, as the weights sum to 1
        mixed_rows.append((weights.unsqueeze(-1) * e).sum(-2))
    m = torch.stack(mixed_rows, -2)  # [..., H, E]
    o = torch.einsum("...he,hde->...hd", m, wv.unflatten(0, (heads, d))).flatten(-2) + bv
    x = _linear(params, f"{TRUNK}attention.out_proj.", o) + e[..., 0, :]
    i = 0
    while f"{TRUNK}out.{i}.weight" in params:  # out: (Linear, ReLU) x out_layers
        x = torch.relu(_linear(params, f"{TRUNK}out.{i}.", x))
        i += 2
    return x


def functional_qnet(algo: str, encoder: str, heads: int = 2) -> Callable[[Params, torch.Tensor], torch.Tensor]:
    """`f(params, observation) -> action_value` of one member of `make_qnet(algo, ..., encoder=encoder, heads=heads)`
    (any `num_cells`, `embed`, `fourier`, `interactions` and `out_layers`: the parameters' names and shapes hold
    them)."""

    trunks = {"mlp": _mlp_trunk, "attention": partial(_attention_trunk, heads=heads),
              "pair_attention": partial(_attention_trunk, heads=heads, pair=True)}
    if encoder not in trunks:  # the batched backend trains every run, one seed too, through this twin
        raise ValueError(f"encoder {encoder!r} has no functional twin: write its trunk beside _attention_trunk in "
                         "trl_torchrl/modules/stacked.py (tests/test_members.py compares the two)")
    trunk = trunks[encoder]

    def f(params: Params, obs: torch.Tensor) -> torch.Tensor:
        h = trunk(params, obs)
        if algo == "dqn":
            return _linear(params, HEAD1, h)
        value, advantage = _linear(params, HEAD1, h), _linear(params, HEAD2, h)
        return value + advantage - advantage.mean(-1, keepdim=True)

    return f
