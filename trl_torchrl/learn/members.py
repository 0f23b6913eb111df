"""K members in one process: their stacked learner and the policy that acts for all of them at once.

The batched env holds K x B scenes, member k's scenes being rows k*B .. (k+1)*B - 1. `StackedPolicy` computes every
member's greedy action with one vmapped forward over the stacked parameters, then lets each member's own exploration
module (its expert, schedule and random generator) pick its actions.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from trl_torchrl.learn.stacked import StackedDQN, UpdateConfig
from trl_torchrl.modules import TransferExploration, make_qnet, net_config
from trl_torchrl.modules.stacked import functional_qnet, stack_qnets


def member_qnet(cfg, obs_shape: Sequence[int], n_actions: int, seed: int, device: torch.device) -> torch.nn.Module:
    """Member `seed`'s freshly initialised Q-net: its weights depend on its seed only."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return make_qnet(obs_shape=obs_shape, n_actions=n_actions, **net_config(cfg.algo)).to(device)


def build_stacked_learner(cfg, env, seeds: Sequence[int], device: torch.device, compile: bool = False,
                          init: Sequence[dict | None] | None = None) -> StackedDQN:
    """The stacked learner of members `seeds` for the env's specs; `init[k]`, when given, is a state dict member k's
    Q-net starts from (transfer.init=expert)."""
    obs_shape = env.observation_spec["observation"].shape[len(env.batch_size):]
    n_actions = int(env.action_spec.space.n)
    qnets = [member_qnet(cfg, obs_shape, n_actions, s, device) for s in seeds]
    for qnet, state in zip(qnets, init or [None] * len(qnets)):
        if state is not None:
            qnet.load_state_dict(state)
    a = cfg.algo
    ucfg = UpdateConfig(gamma=a.gamma, lr=a.lr, lr_end=a.lr_end, lr_decay_updates=a.lr_decay_updates, loss=a.loss,
                        double_dqn=a.double_dqn, grad_clip=a.grad_clip, target_update=a.target_update,
                        target_period=a.target_period, tau=a.tau, average=a.average)
    return StackedDQN(functional_qnet(a.name, a.encoder, a.heads), stack_qnets(qnets), ucfg, compile=compile)


class StackedPolicy(TensorDictModuleBase):
    """observation [K*B, ...] -> action, action_value, transfer_rule: the greedy action of each member's stacked
    Q-net, then member k's exploration on its B scenes."""

    def __init__(self, learner: StackedDQN, explorations: Sequence[TransferExploration]) -> None:
        super().__init__()
        self.in_keys = ["observation"]
        self.out_keys = ["action", "action_value", "transfer_rule"]
        self.learner, self.explorations = learner, list(explorations)
        self._q = torch.vmap(learner.qf)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.learner.members
        obs = tensordict.get("observation")
        with torch.no_grad():
            q = self._q(self.learner.params, obs.unflatten(0, (k, -1)))  # [K, B, A]
        greedy = q.argmax(-1)
        parts = tensordict.view(k, -1)
        actions, rules = [], []
        for m, explore in enumerate(self.explorations):
            member = parts[m].select("observation").set("action", greedy[m])
            member = explore(member)
            actions.append(member.get("action"))
            rules.append(member.get("transfer_rule"))
        tensordict.set("action", torch.cat(actions))
        tensordict.set("action_value", q.flatten(0, 1))
        tensordict.set("transfer_rule", torch.cat(rules))
        return tensordict
