"""The DQN update of K independent members at once: one vmapped (optionally compiled) function.

Each member has its own parameters, target parameters, Adam moments and step count, update counter and replay
samples; nothing is shared but the shapes, so a member's numbers do not depend on the others'. The update of one
member is DQNLoss's (TD(0) target from the target network, Double DQN optional, l2 or smooth-l1), followed by
gradient-norm clipping, Adam, and a hard or soft target update, all written as tensor functions of the stacked
state so that `torch.vmap` maps them over members and `torch.compile` can fuse the whole step.
"""

from __future__ import annotations

import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch.func import grad, vmap

from trl_torchrl.modules.stacked import Params

BATCH_KEYS = ("observation", "action", "next_observation", "reward", "terminated")


@dataclass
class UpdateConfig:
    gamma: float
    lr: float
    loss: str = "l2"  # l2 or smooth_l1
    double_dqn: bool = False
    grad_clip: float = 10.0
    target_update: str = "hard"  # hard or soft
    target_period: int = 512
    tau: float = 0.005
    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8


def _member_step(qf: Callable, cfg: UpdateConfig):
    """One member's update as a pure function: (params, target, exp_avg, exp_avg_sq, step, updates, batch) ->
    (params, target, exp_avg, exp_avg_sq, step, updates, td_loss, max_q)."""

    def loss_fn(p: Params, target: Params, batch: dict[str, torch.Tensor]):
        q = qf(p, batch["observation"])
        q_taken = q.gather(-1, batch["action"].unsqueeze(-1)).squeeze(-1)
        with torch.no_grad():
            q_next = qf(target, batch["next_observation"])
            if cfg.double_dqn:
                best = qf(p, batch["next_observation"]).argmax(-1, keepdim=True)
                next_value = q_next.gather(-1, best).squeeze(-1)
            else:
                next_value = q_next.max(-1).values
            y = batch["reward"] + cfg.gamma * (1.0 - batch["terminated"]) * next_value
        if cfg.loss == "l2":
            loss = F.mse_loss(q_taken, y)
        else:
            loss = F.smooth_l1_loss(q_taken, y)
        return loss, (loss.detach(), q.detach().max(-1).values.mean())

    b1, b2 = cfg.betas

    def step_fn(p, target, m, v, step, updates, batch):
        g, (loss, max_q) = grad(loss_fn, has_aux=True)(p, target, batch)
        norm = torch.sqrt(sum((x * x).sum() for x in g.values()))
        clip = torch.clamp(cfg.grad_clip / (norm + 1e-6), max=1.0)  # as torch.nn.utils.clip_grad_norm_
        step = step + 1
        bc1, bc2 = 1 - b1 ** step, 1 - b2 ** step
        new_p, new_m, new_v = {}, {}, {}
        for k, x in p.items():  # Adam, as torch.optim.Adam computes it
            gk = g[k] * clip
            new_m[k] = m[k] * b1 + gk * (1 - b1)
            new_v[k] = v[k] * b2 + gk * gk * (1 - b2)
            denom = torch.sqrt(new_v[k]) / torch.sqrt(bc2) + cfg.eps
            new_p[k] = x - (cfg.lr / bc1) * new_m[k] / denom
        updates = updates + 1
        if cfg.target_update == "hard":
            # as TorchRL's HardUpdate counts: the copy comes on every (period + 1)-th update
            copy = (updates % (cfg.target_period + 1)) == 0
            new_t = {k: torch.where(copy, new_p[k], t) for k, t in target.items()}
        else:
            new_t = {k: t + cfg.tau * (new_p[k] - t) for k, t in target.items()}
        return new_p, new_t, new_m, new_v, step, updates, loss, max_q

    return step_fn


class StackedDQN:
    """The learner state of K members and their update.

    `params`, `target`, `exp_avg`, `exp_avg_sq`: stacked parameter dicts ([K, ...] each); `step` and `updates`:
    [K] counters (Adam's step, updates done). `update(batch)` takes a dict of [K, batch, ...] tensors and returns the
    members' TD losses and mean max-Q ([K] each)."""

    def __init__(self, qf: Callable, params: Params, cfg: UpdateConfig, compile: bool = False) -> None:
        self.cfg, self.qf = cfg, qf
        self.params = {k: v.detach().clone() for k, v in params.items()}
        self.target = {k: v.detach().clone() for k, v in params.items()}
        self.exp_avg = {k: torch.zeros_like(v) for k, v in params.items()}
        self.exp_avg_sq = {k: torch.zeros_like(v) for k, v in params.items()}
        k0 = next(iter(params.values())).shape[0]
        device = next(iter(params.values())).device
        self.step = torch.zeros(k0, device=device)
        self.updates = torch.zeros(k0, dtype=torch.int64, device=device)
        self._eager = vmap(_member_step(qf, cfg))
        self._fn = self._eager
        self.compile_seconds: float | None = None
        self._compile_pending = compile

    @property
    def members(self) -> int:
        return self.step.shape[0]

    def _compiled(self, batch: dict[str, torch.Tensor]):
        """Compile on the first call (timed); on any failure, go on eagerly with one warning line."""
        self._compile_pending = False
        t0 = time.perf_counter()
        try:
            fn = torch.compile(self._eager, dynamic=False)
            out = fn(self.params, self.target, self.exp_avg, self.exp_avg_sq, self.step, self.updates, batch)
        except Exception as err:  # noqa: BLE001 - any compiler failure falls back to the same function, eager
            first = (str(err).strip().splitlines() or [type(err).__name__])[0][:200]
            print(f"warning: algo.compile=true failed ({type(err).__name__}: {first}); training eagerly: "
                  "set algo.compile=false to skip the attempt", file=sys.stderr)
            return None
        self.compile_seconds = time.perf_counter() - t0
        self._fn = fn
        return out

    def update(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        out = self._compiled(batch) if self._compile_pending else None
        if out is None:
            out = self._fn(self.params, self.target, self.exp_avg, self.exp_avg_sq, self.step, self.updates, batch)
        self.params, self.target, self.exp_avg, self.exp_avg_sq, self.step, self.updates, loss, max_q = out
        return loss, max_q

    # -- one member's state, for its own checkpoint -----------------------------------------------------------
    def member_state_dict(self, k: int) -> dict:
        def take(d: Params) -> Params:
            return {n: t[k].detach().clone() for n, t in d.items()}

        return {"params": take(self.params), "target": take(self.target), "exp_avg": take(self.exp_avg),
                "exp_avg_sq": take(self.exp_avg_sq), "step": float(self.step[k]), "updates": int(self.updates[k])}

    def load_member_state_dict(self, k: int, state: dict) -> None:
        for name in ("params", "target", "exp_avg", "exp_avg_sq"):
            d = getattr(self, name)
            for n, t in state[name].items():
                d[n][k] = t.to(d[n].device)
        self.step[k] = state["step"]
        self.updates[k] = state["updates"]


warnings.filterwarnings("ignore", message=r".*There is a performance drop because we have not yet implemented")
