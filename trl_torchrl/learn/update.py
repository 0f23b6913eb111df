"""The single-run DQN update, through TorchRL's components: sample -> DQNLoss -> backward -> clip -> Adam ->
target update."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import ReplayBuffer
from torchrl.objectives import DQNLoss
from torchrl.objectives.utils import TargetNetUpdater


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
