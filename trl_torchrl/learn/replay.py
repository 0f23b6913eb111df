"""Replay for K members stepped in lock step: one stacked ring buffer, each member sampling its own stream.

Every collector batch brings each member the same number of transitions, so one write cursor serves all members;
sampling draws each member's indices from its own `torch.Generator`, so a member's samples depend only on its seed
and its own data. (TorchRL's buffers sample over the storage's dims jointly, which would couple the members.)

n-step returns are formed when sampling: a batch holds one transition per scene, in scene order, so the next
transition of the same scene was written `stride` (scenes per member) rows later. A sampled transition sums the
rewards of up to n consecutive steps of its episode and bootstraps from the last one's next observation, with
discount gamma^m over its m steps; it stops early at the episode's end and at the newest row written.

Prioritized (Schaul et al. 2016, proportional): a transition is drawn with probability p^alpha / sum p^alpha, p its
last absolute TD error (new ones: the largest p so far), and weighted by (P(i) / min P)^-beta, as TorchRL's
PrioritizedSampler weighs. Draws invert each member's cumulative priorities with uniforms from its own generator.
"""

from __future__ import annotations

import torch


class StackedReplay:
    def __init__(self, members: int, capacity: int, batch_size: int, generators: list[torch.Generator],
                 device: torch.device | str = "cpu", n_steps: int = 1, gamma: float = 1.0, prioritized: bool = False,
                 alpha: float = 0.6, beta: float = 0.4, beta_updates: int = 40000) -> None:
        if len(generators) != members:
            raise ValueError(f"one generator per member: {members} members, {len(generators)} generators")
        self.members, self.capacity, self.batch_size = members, int(capacity), int(batch_size)
        self.generators, self.device = generators, torch.device(device)
        self.n_steps, self.gamma = int(n_steps), float(gamma)
        self.storage: dict[str, torch.Tensor] = {}
        self.cursor, self.size, self.stride = 0, 0, 0
        self.prioritized, self.alpha, self.beta, self.beta_updates = prioritized, alpha, beta, beta_updates
        # p^alpha of each stored transition, and each member's largest p so far (what new transitions get)
        self.priority = torch.zeros((members, self.capacity), dtype=torch.float64, device=self.device)
        self.max_priority = torch.ones(members, dtype=torch.float64, device=self.device)
        self._index: torch.Tensor | None = None  # the last sample's rows, whose priorities `update_priority` sets

    def extend(self, batch: dict[str, torch.Tensor]) -> None:
        """Append [K, n, ...] transitions (observation, action, next_observation, reward, terminated, done), one
        per scene in scene order, the same scenes every time."""
        n = batch["action"].shape[1]
        if self.n_steps > 1 and self.stride and n != self.stride:
            raise ValueError(f"every extend brings one transition per scene: {self.stride} before, {n} now")
        self.stride = n
        if self.n_steps == 1:  # `done` only serves n-step returns
            batch = {k: v for k, v in batch.items() if k != "done"}
        if self.storage and batch.keys() - self.storage.keys():
            raise ValueError(f"the replay was restored without {sorted(batch.keys() - self.storage.keys())}: resume "
                             "with the settings the run was started with (algo.n_steps)")
        if not self.storage:
            self.storage = {k: torch.zeros((self.members, self.capacity, *v.shape[2:]), dtype=v.dtype,
                                           device=self.device) for k, v in batch.items()}
        idx = (self.cursor + torch.arange(n)) % self.capacity
        for k, v in batch.items():
            self.storage[k][:, idx] = v.to(self.device)
        if self.prioritized:
            self.priority[:, idx] = (self.max_priority ** self.alpha).unsqueeze(1)
        self.cursor = (self.cursor + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def refresh(self, column: str, fn) -> None:
        """Recompute a derived column from the stored next observations: column = fn([K, size, ...]) -> [K, size]."""
        values = fn(self.storage["next_observation"][:, :self.size])
        if column not in self.storage:
            self.storage[column] = torch.zeros((self.members, self.capacity), dtype=values.dtype, device=self.device)
        self.storage[column][:, :self.size] = values

    def sample(self, updates: list[int] | None = None) -> dict[str, torch.Tensor]:
        """[K, batch_size, ...] transitions, with replacement from what each member has stored: uniformly, or by
        priority with their importance `weight` (beta annealed over the members' `updates` so far). With
        n_steps > 1, each is an n-step transition (summed `reward`, its `discount`, the last step's `terminated` and
        next observation); where the replay caches target values (`next_value`), they replace the next
        observation."""
        rows = torch.arange(self.members, device=self.device).unsqueeze(1)
        if self.prioritized:
            idx, weight = self._prioritized(rows, updates or [0] * self.members)
        else:
            idx = torch.stack([torch.randint(self.size, (self.batch_size,), generator=g) for g in self.generators])
            idx = idx.to(self.device)
        if self.n_steps == 1:  # with cached target values, the update does not read the next observation
            skip = "next_observation" if "next_value" in self.storage else None
            out = {k: v[rows, idx] for k, v in self.storage.items() if k != skip}
        else:
            out = self._n_step(rows, idx)
        if self.prioritized:
            out["weight"] = weight
        return out

    def _prioritized(self, rows: torch.Tensor, updates: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
        prio = self.priority[:, :self.size]
        cdf = prio.cumsum(1)
        u = torch.stack([torch.rand(self.batch_size, generator=g, dtype=torch.float64) for g in self.generators])
        idx = torch.searchsorted(cdf, u.to(self.device) * cdf[:, -1:]).clamp_max(self.size - 1)
        beta = torch.tensor([self.beta + (1.0 - self.beta) * min(1.0, n / self.beta_updates) for n in updates],
                            dtype=torch.float64, device=self.device)
        weight = (prio[rows, idx] / prio.min(1, keepdim=True).values) ** -beta.unsqueeze(1)
        self._index = idx
        return idx, weight.float()

    def update_priority(self, td_error: torch.Tensor) -> None:
        """The last sample's priorities from its [K, batch_size] absolute TD errors."""
        p = td_error.detach().to(self.device, torch.float64) + 1e-6  # never 0: every transition stays drawable
        rows = torch.arange(self.members, device=self.device).unsqueeze(1)
        self.priority[rows, self._index] = p ** self.alpha
        self.max_priority = torch.maximum(self.max_priority, p.max(1).values)

    def _n_step(self, rows: torch.Tensor, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        reward, done = self.storage["reward"], self.storage["done"]
        written_after = (self.cursor - 1 - idx) % self.capacity  # rows newer than idx
        ret, last = reward[rows, idx].clone(), idx
        discount = torch.full_like(ret, self.gamma)
        going = done[rows, idx] < 0.5
        for m in range(1, self.n_steps):
            pos = (idx + m * self.stride) % self.capacity
            going = going & (written_after >= m * self.stride)
            ret = ret + going * self.gamma ** m * reward[rows, pos]
            last = torch.where(going, pos, last)
            discount = torch.where(going, self.gamma ** (m + 1), discount)
            going = going & (done[rows, pos] < 0.5)
        out = {"observation": self.storage["observation"][rows, idx], "action": self.storage["action"][rows, idx],
               "reward": ret, "terminated": self.storage["terminated"][rows, last], "discount": discount}
        cached = "next_value" if "next_value" in self.storage else "next_observation"
        out[cached] = self.storage[cached][rows, last]
        return out

    def member_state_dict(self, k: int) -> dict:
        state = {"storage": {n: v[k, :self.size].clone() for n, v in self.storage.items()}, "cursor": self.cursor,
                 "size": self.size, "stride": self.stride, "generator": self.generators[k].get_state()}
        if self.prioritized:
            state["priority"] = (self.priority[k, :self.size].clone(), float(self.max_priority[k]))
        return state

    def load_member_state_dict(self, k: int, state: dict) -> None:
        """Member k's stored transitions and sampler. The members of a run are checkpointed together, so they share
        the write cursor; restoring members saved at different points is an error."""
        stored = state["storage"]
        if not self.storage:
            self.storage = {n: torch.zeros((self.members, self.capacity, *v.shape[1:]), dtype=v.dtype,
                                           device=self.device) for n, v in stored.items()}
            self.cursor, self.size, self.stride = state["cursor"], state["size"], state.get("stride", 0)
        if (state["cursor"], state["size"]) != (self.cursor, self.size):
            raise ValueError("the members' checkpoints were written at different points: resume them one by one")
        for n, v in stored.items():
            self.storage[n][k, :self.size] = v.to(self.device)
        self.generators[k].set_state(state["generator"])
        if self.prioritized != ("priority" in state):
            raise ValueError("the replay was saved with another algo.replay: resume with the settings the run was "
                             "started with")
        if self.prioritized:
            priority, self.max_priority[k] = state["priority"]
            self.priority[k, :self.size] = priority.to(self.device)


def member_batch(data, bootstrap_timeouts: bool) -> dict[str, torch.Tensor]:
    """[K, B] collector transitions as the stacked replay's columns (without `bootstrap_timeouts`, time-outs are
    terminal too; `done` ends an n-step return either way)."""
    nxt = data["next"]
    terminated = nxt["terminated"] if bootstrap_timeouts else nxt["done"]
    return {"observation": data["observation"], "action": data["action"], "next_observation": nxt["observation"],
            "reward": nxt["reward"].squeeze(-1), "terminated": terminated.squeeze(-1).float(),
            "done": nxt["done"].squeeze(-1).float()}
