"""The single-run DQN update, through TorchRL's components: sample -> DQNLoss -> backward -> clip -> Adam ->
target update."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from torch.optim.swa_utils import AveragedModel
from tensordict import TensorDictBase
from torchrl.data import ReplayBuffer
from torchrl.objectives import DQNLoss
from torchrl.objectives.utils import TargetNetUpdater

MAX_Q_EVERY = 8  # updates between mean-max-Q samples (logged per episode, as train/max_q)
REPLAY_KEYS = ["observation", "action", ("next", "observation"), ("next", "reward"), ("next", "done"),
               ("next", "terminated")]


def scheduled_lr(lr: float, lr_end: float | None, decay_updates: int, update):
    """The learning rate of update number `update` (1 for the first; an int, or a tensor inside the stacked update):
    linear from lr to lr_end over decay_updates updates, then lr_end; lr throughout without lr_end."""
    if lr_end is None:
        return lr
    done = (update - 1) / decay_updates
    done = done.clamp(max=1.0) if isinstance(done, torch.Tensor) else min(done, 1.0)
    return lr + (lr_end - lr) * done


def dqn_update(buffer: ReplayBuffer, loss: DQNLoss, optim: torch.optim.Optimizer, updater: TargetNetUpdater,
               grad_clip: float) -> tuple[torch.Tensor, TensorDictBase]:
    """One gradient step on a replay sample; returns the TD loss (detached) and the sample."""
    sample = buffer.sample()
    loss_td = loss(sample)
    optim.zero_grad()
    loss_td["loss"].backward()
    torch.nn.utils.clip_grad_norm_(loss.parameters(), grad_clip)
    optim.step()
    updater.step()
    return loss_td["loss"].detach(), sample


def replay_batch(data: TensorDictBase, bootstrap_timeouts: bool) -> TensorDictBase:
    """The columns of collector transitions the replay keeps. The loss bootstraps unless terminated: without
    `bootstrap_timeouts`, time-outs are made terminal too."""
    batch = data.select(*REPLAY_KEYS)
    if not bootstrap_timeouts:
        batch.set(("next", "terminated"), batch.get(("next", "done")).clone())
    return batch


class Learner:
    """A single run's Q-net, DQN loss, Adam, target updater and replay buffer. `update(n, counters)` takes n gradient
    steps, counting them in `counters["updates"]`, and returns their TD losses and, every MAX_Q_EVERY-th update, the
    sample's mean max-Q (a second forward pass: a sample of the updates is enough). With an `average`
    (torch's AveragedModel of the Q-net), each step also updates it."""

    def __init__(self, qnet: torch.nn.Module, loss: DQNLoss, optim: torch.optim.Optimizer, updater: TargetNetUpdater,
                 buffer: ReplayBuffer, grad_clip: float, lr: Callable[[int], float] | None = None,
                 average: AveragedModel | None = None) -> None:
        self.qnet, self.loss, self.optim, self.updater, self.buffer = qnet, loss, optim, updater, buffer
        self.grad_clip, self.lr = grad_clip, lr  # lr: update number -> learning rate (None: the optimizer's)
        self.average = average

    @property
    def eval_qnet(self) -> torch.nn.Module:
        """The network evaluated and saved: the average where one is kept."""
        return self.qnet if self.average is None else self.average.module

    def update(self, n: int, counters: dict[str, Any]) -> tuple[list[float], list[float]]:
        losses, max_q = [], []
        for _ in range(n):
            if self.lr is not None:  # from the update counter, so that a resumed run continues the schedule
                for group in self.optim.param_groups:
                    group["lr"] = self.lr(counters["updates"] + 1)
            td_loss, sample = dqn_update(self.buffer, self.loss, self.optim, self.updater, self.grad_clip)
            if self.average is not None:
                self.average.update_parameters(self.qnet)
            counters["updates"] += 1
            losses.append(td_loss.item())
            if counters["updates"] % MAX_Q_EVERY == 0:
                with torch.no_grad():
                    max_q.append(self.qnet(sample.select("observation"))["action_value"].max(-1)[0].mean().item())
        return losses, max_q
