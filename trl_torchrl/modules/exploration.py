"""Exploration: an epsilon schedule and the three-rule transfer policy of Section II.C (eq. 13).

At environment step t the action comes from
  - the expert's greedy action with p1 = beta0 * max(0, 1 - t / T_tran)      (transfer rule)
  - a uniformly random action with p2 = eps(t) * (1 - p1)                    (exploration rule)
  - the student's greedy action with p3 = (1 - eps(t)) * (1 - p1)            (exploitation rule)
With no expert (or beta0 = 0) this is plain epsilon-greedy. In deterministic exploration mode (evaluation) the
module leaves the student's greedy action in place.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import TensorSpec
from torchrl.envs.utils import ExplorationType, exploration_type

STUDENT, RANDOM, EXPERT = 0, 1, 2
RULES = {STUDENT: "student", RANDOM: "random", EXPERT: "expert"}
SCHEDULES = ("linear", "exponential")


def epsilon(t: float, eps_init: float, eps_end: float, steps: int, schedule: str = "linear") -> float:
    """eps(t) over the initial exploration period T_exp = `steps`: linear reaches eps_end at T_exp; exponential decays
    with time constant T_exp / ln(100), i.e. 99% of the way to eps_end at T_exp."""
    if schedule == "linear":
        return eps_end + (eps_init - eps_end) * max(0.0, 1.0 - t / max(steps, 1))
    if schedule == "exponential":
        return eps_end + (eps_init - eps_end) * math.exp(-t * math.log(100.0) / max(steps, 1))
    raise ValueError(f"unknown epsilon schedule {schedule!r}: valid schedules are {', '.join(SCHEDULES)}")


class TransferExploration(TensorDictModuleBase):
    """The three-rule exploration module. Place it after the student's greedy policy (it reads `action`).

    Args:
        action_spec: the env's action spec (random actions are drawn from it).
        expert: the expert's greedy policy (observation -> action), or None. It is frozen here.
        beta0: initial transfer belief; transfer_steps: T_tran (env steps).
        eps_init, eps_end, exploration_steps, schedule: the epsilon schedule over T_exp.
        generator: draw the rules and random actions from this generator (one per member of a K-member run, so
            members explore independently); None: torch's global RNG.
    The schedule position `t` is a buffer: it is saved and restored with the state dict.
    """

    def __init__(
        self,
        action_spec: TensorSpec,
        expert: TensorDictModuleBase | None = None,
        *,
        beta0: float = 0.0,
        transfer_steps: int = 1,
        eps_init: float = 1.0,
        eps_end: float = 0.05,
        exploration_steps: int = 10_000,
        schedule: str = "linear",
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        if not 0.0 <= beta0 <= 1.0:
            raise ValueError(f"beta0 must be in [0, 1], got {beta0}")
        epsilon(0, eps_init, eps_end, exploration_steps, schedule)  # validates the schedule name
        self.in_keys = ["observation", "action"]
        self.out_keys = ["action", "transfer_rule"]
        self.spec = action_spec
        # Kept out of the module tree: the expert's weights are not the student's to save, train or move.
        self.__dict__["expert"] = expert
        if expert is not None:
            expert.requires_grad_(False)
            expert.eval()
        self.beta0, self.transfer_steps = float(beta0), max(int(transfer_steps), 1)
        self.eps_init, self.eps_end = float(eps_init), float(eps_end)
        self.exploration_steps, self.schedule = int(exploration_steps), schedule
        self.generator = generator
        self.register_buffer("t", torch.zeros((), dtype=torch.int64))

    @property
    def p_expert(self) -> float:
        if self.expert is None:
            return 0.0
        return self.beta0 * max(0.0, 1.0 - float(self.t) / self.transfer_steps)

    @property
    def eps(self) -> float:
        return epsilon(float(self.t), self.eps_init, self.eps_end, self.exploration_steps, self.schedule)

    def step(self, frames: int = 1) -> None:
        """Advance the schedules by `frames` environment steps."""
        self.t += frames

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action")
        if exploration_type() not in (ExplorationType.RANDOM, None):
            return tensordict.set("transfer_rule", torch.full_like(action, STUDENT))
        shape = tensordict.batch_size
        # Both uniforms are drawn on every call, so the RNG stream does not depend on which rule fired.
        g = self.generator
        use_expert = torch.rand(shape, device=action.device, generator=g) < self.p_expert
        use_random = ~use_expert & (torch.rand(shape, device=action.device, generator=g) < self.eps)
        if g is None:
            spec = self.spec if self.spec.shape == action.shape else self.spec.expand(action.shape)
            random_action = spec.rand().to(action.device)
        else:
            random_action = torch.randint(int(self.spec.space.n), action.shape, generator=g).to(action)
        action = torch.where(use_random, random_action, action)
        if use_expert.any():
            with torch.no_grad():
                expert_action = self.expert(tensordict.select("observation")).get("action")
            action = torch.where(use_expert, expert_action, action)
        rule = torch.full_like(action, STUDENT)
        rule = torch.where(use_random, RANDOM, rule)
        rule = torch.where(use_expert, EXPERT, rule)
        return tensordict.set("action", action).set("transfer_rule", rule)
