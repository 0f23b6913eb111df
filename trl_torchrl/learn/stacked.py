"""The DQN update of K independent members at once: one vmapped (optionally compiled) function.

Each member has its own parameters, target parameters, Adam moments and step count, update counter and replay
samples; nothing is shared but the shapes, so a member's numbers do not depend on the others'. The update of one
member is DQNLoss's (the TD target from the target network, or from the replay's n-step return and its discount,
or from the replay's cached target values; Double DQN optional; l2 or smooth-l1), then gradient-norm clipping, Adam
and a soft target update, all written as tensor functions of the stacked state so that `torch.vmap` maps them over
members and `torch.compile` fuses the step. Hard target copies, rare, are made outside it when due.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch.func import grad, vmap

from trl_torchrl.learn.update import scheduled_lr
from trl_torchrl.modules.stacked import Params

@dataclass
class UpdateConfig:
    gamma: float
    lr: float
    lr_end: float | None = None  # linear decay from lr to lr_end over lr_decay_updates (None: constant)
    lr_decay_updates: int = 40000
    loss: str = "l2"  # l2 or smooth_l1
    double_dqn: bool = False
    grad_clip: float = 10.0
    target_update: str = "hard"  # hard or soft
    target_period: int = 512
    tau: float = 0.005
    average: float | None = None  # decay of the weights' exponential moving average (None: none kept)
    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8


class FlatLayout:
    """Where each named parameter lies in a member's flat parameter vector: Adam and the target update then run as
    a few long vectorised loops over [K, P] instead of one short loop per tensor."""

    def __init__(self, params: Params) -> None:
        self.names = list(params)
        self.shapes = [tuple(params[n].shape[1:]) for n in self.names]
        self.sizes = [math.prod(shape) for shape in self.shapes]

    def flatten(self, params: Params) -> torch.Tensor:
        """[K, ...] tensors -> [K, P]."""
        return torch.cat([params[n].reshape(params[n].shape[0], -1) for n in self.names], 1)

    def unflatten(self, flat: torch.Tensor) -> Params:
        """[..., P] -> views [..., *shape] by name."""
        lead = flat.shape[:-1]
        return {n: t.view(*lead, *shape) for n, t, shape in zip(self.names, flat.split(self.sizes, -1), self.shapes)}


def _member_step(qf: Callable, cfg: UpdateConfig, layout: FlatLayout):
    """One member's update as a pure function of flat vectors: (params, target, exp_avg, exp_avg_sq, step, batch) ->
    (params, target, exp_avg, exp_avg_sq, step, td_loss, max_q, |td error| per sample)."""

    def loss_fn(flat: torch.Tensor, target_flat: torch.Tensor, batch: dict[str, torch.Tensor]):
        p, target = layout.unflatten(flat), layout.unflatten(target_flat)
        q = qf(p, batch["observation"])
        q_taken = q.gather(-1, batch["action"].unsqueeze(-1)).squeeze(-1)
        with torch.no_grad():
            if "next_value" in batch:  # the replay's cache of the target network's max over next actions
                next_value = batch["next_value"]
            elif cfg.double_dqn:
                best = qf(p, batch["next_observation"]).argmax(-1, keepdim=True)
                next_value = qf(target, batch["next_observation"]).gather(-1, best).squeeze(-1)
            else:
                next_value = qf(target, batch["next_observation"]).max(-1).values
            discount = batch["discount"] if "discount" in batch else cfg.gamma  # n-step: gamma^m over m steps
            y = batch["reward"] + discount * (1.0 - batch["terminated"]) * next_value
        distance = F.mse_loss if cfg.loss == "l2" else F.smooth_l1_loss
        if "weight" in batch:  # prioritized replay: importance weights undo the sampling's bias
            loss = (distance(q_taken, y, reduction="none") * batch["weight"]).mean()
        else:
            loss = distance(q_taken, y)
        td = (q_taken - y).detach().abs()
        return loss, (loss.detach(), q.detach().max(-1).values.mean(), td)

    b1, b2 = cfg.betas

    def step_fn(p, target, m, v, step, batch):
        g, (loss, max_q, td) = grad(loss_fn, has_aux=True)(p, target, batch)
        g = g * torch.clamp(cfg.grad_clip / (g.norm() + 1e-6), max=1.0)  # as torch.nn.utils.clip_grad_norm_
        step = step + 1
        bc1, bc2 = 1 - b1 ** step, 1 - b2 ** step
        m = m * b1 + g * (1 - b1)  # Adam, as torch.optim.Adam computes it
        v = v * b2 + g * g * (1 - b2)
        lr = scheduled_lr(cfg.lr, cfg.lr_end, cfg.lr_decay_updates, step)
        p = p - (lr / bc1) * m / (torch.sqrt(v) / torch.sqrt(bc2) + cfg.eps)
        if cfg.target_update == "soft":  # hard copies are made by StackedDQN.update, when they are due
            target = target + cfg.tau * (p - target)
        return p, target, m, v, step, loss, max_q, td

    return step_fn


def _compile_warning(err: Exception, fallback: str = "training eagerly") -> None:
    from torch._inductor.runtime.cache_dir_utils import default_cache_dir

    first = (str(err).strip().splitlines() or [type(err).__name__])[0][:200]
    cache = os.environ.get("TORCHINDUCTOR_CACHE_DIR") or default_cache_dir()
    print(f"warning: algo.compile=true failed ({type(err).__name__}: {first}); {fallback}: "
          f"set algo.compile=false to skip the attempt (where a compile was stopped part-way, deleting torch's compile "
          f"cache {cache} mends it)", file=sys.stderr)


def _prepare_compile() -> None:
    # Every learner's update and target values are the same vmap code object to dynamo, cached once per learner,
    # shape and grad mode: past the default limit of 8 (several learners in one process, as in the tests and the
    # learner benchmark), it would quietly run them eagerly.
    torch._dynamo.config.recompile_limit = max(torch._dynamo.config.recompile_limit, 64)
    _cache_per_capability()


def _cache_per_capability() -> None:
    """Give each ATEN_CPU_CAPABILITY its own compile cache, unless one was chosen.

    Torch's compile caches do not key on the variable: a graph cached under the machine's own capability, loaded
    in a process that forces another (`ATEN_CPU_CAPABILITY=avx2`, to replay runs made on an AVX2 machine), crashes
    it with a segmentation fault."""
    from torch._inductor.runtime.cache_dir_utils import default_cache_dir

    cap, default = os.environ.get("ATEN_CPU_CAPABILITY"), os.path.abspath(default_cache_dir())
    # importing torch._inductor (tensordict does) already sets the variable to the default directory
    if cap and os.environ.get("TORCHINDUCTOR_CACHE_DIR", default) == default:
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = f"{default}_{cap.lower()}"


class StackedDQN:
    """The learner state of K members and their update.

    `flat`, `target`, `exp_avg`, `exp_avg_sq`: [K, P] (each member's parameters as one vector, `layout` names
    them; `params` gives them by name); `step`: [K] Adam step counts; `updates`: each member's updates so far
    (host ints).
    `average`: [K, P], with `cfg.average`, the exponential moving average of `flat` over the updates (from the
    initial weights), what `eval_params` gives to evaluate; the online `flat` acts and learns.
    `update(batch)` takes a dict of [K, batch, ...] tensors (with `weight`: importance-weighted) and returns the
    members' TD losses and mean max-Q ([K] each); `td_error` keeps the batch's absolute TD errors ([K, batch]).

    With hard target copies and plain DQN targets, the target network's value of a stored next observation only
    changes when the target is copied, so the replay can keep it (`caches_targets`): `store` adds it to what enters
    the replay, `learn` refreshes the replay's values after a copy. A period of 512 updates samples 32,768 next
    observations from at most buffer_size stored ones, so the cache computes each value about half as often, and
    in large batches."""

    def __init__(self, qf: Callable, params: Params, cfg: UpdateConfig, compile: bool = False,
                 cache_targets: bool = True) -> None:
        self.cfg, self.qf = cfg, qf
        self.layout = FlatLayout(params)
        self.flat = self.layout.flatten(params).detach().clone()
        self.target = self.flat.clone()
        self.average = None if cfg.average is None else self.flat.clone()
        self.exp_avg = torch.zeros_like(self.flat)
        self.exp_avg_sq = torch.zeros_like(self.flat)
        k0, device = self.flat.shape[0], self.flat.device
        self.step = torch.zeros(k0, device=device)
        self._eager = vmap(_member_step(qf, cfg, self.layout))
        layout = self.layout
        self._target_eager = vmap(lambda flat, obs: qf(layout.unflatten(flat), obs).max(-1).values)
        self._target_fn = self._target_eager
        self._fn = self._eager
        self.compile_seconds: float | None = None
        self._compile, self._compile_pending = compile, compile
        # a failed update compile keeps the target values eager too (as they were before it); a failed target
        # compile leaves the update's to be tried
        self._compile_failed = self._target_compile_failed = False
        self.updates = [0] * k0  # per member, on the host: when a hard copy is due is known without the device
        self.td_error: torch.Tensor | None = None
        self._cache_targets = cache_targets

    @property
    def caches_targets(self) -> bool:
        return self._cache_targets and self.cfg.target_update == "hard" and not self.cfg.double_dqn

    @torch.no_grad()
    def target_values(self, next_observation: torch.Tensor, chunk: int = 256) -> torch.Tensor:
        """[K, N, ...] next observations -> [K, N] max over actions of each member's target network, in chunks of
        `chunk` (the last one padded) or, for fewer, all at once: a compiled learner compiles two shapes, one env
        step's transitions and a refresh's chunk."""
        n = next_observation.shape[1]
        chunk = min(chunk, n)
        values = []
        for part in next_observation.split(chunk, 1):
            short = chunk - part.shape[1]
            if short:
                part = torch.cat([part, part[:, :1].expand(-1, short, *part.shape[2:])], 1)
            values.append(self._target_max(part)[:, :chunk - short])
        return torch.cat(values, 1)

    def _target_max(self, obs: torch.Tensor) -> torch.Tensor:
        if (self._target_fn is self._target_eager and self._compile and any(self.updates)
                and not (self._compile_failed or self._target_compile_failed)):
            # compiled from the first update on, counted over the run, not the process: a resumed run computes
            # these values (compiled and eager round apart) as the run it continues did
            _prepare_compile()
            self._target_fn = torch.compile(self._target_eager, dynamic=False)  # compiles on its first use
        if self._target_fn is self._target_eager:
            return self._target_eager(self.target, obs)
        try:
            return self._target_fn(self.target, obs)
        except Exception as err:  # noqa: BLE001 - as the update: a compiler failure goes on eagerly
            self._target_fn, self._target_compile_failed = self._target_eager, True
            _compile_warning(err, "computing the cached target values eagerly")
            return self._target_eager(self.target, obs)

    def store(self, replay, batch: dict[str, torch.Tensor]) -> None:
        """Put [K, n] transitions into `replay`, with their target values where the learner caches them."""
        if self.caches_targets:
            if replay.storage and "next_value" not in replay.storage:  # restored from a replay saved without them
                replay.refresh("next_value", self.target_values)
            batch = {**batch, "next_value": self.target_values(batch["next_observation"])}
        replay.extend(batch)

    def learn(self, replay, n: int) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """n updates on samples of `replay` (filled by `store`), refreshing its cached target values after each
        target copy."""
        losses, max_qs = [], []
        for _ in range(n):
            loss, max_q = self.update(replay.sample(self.updates))
            if replay.prioritized:
                replay.update_priority(self.td_error)
            losses.append(loss)
            max_qs.append(max_q)
            if self.caches_targets and any(self._copied()):  # the copy was made in `update`
                replay.refresh("next_value", self.target_values)
        return losses, max_qs

    def _copied(self) -> list[bool]:
        """Per member, whether its last update made a hard copy: as TorchRL's HardUpdate counts, the copy comes on
        every (period + 1)-th update."""
        return [self.cfg.target_update == "hard" and u % (self.cfg.target_period + 1) == 0 for u in self.updates]

    @property
    def members(self) -> int:
        return self.step.shape[0]

    @property
    def params(self) -> Params:
        """The members' parameters by name, [K, ...] views of `flat`."""
        return self.layout.unflatten(self.flat)

    @property
    def eval_params(self) -> Params:
        """The parameters evaluated and saved as a member's network: the moving average where one is kept."""
        return self.params if self.average is None else self.layout.unflatten(self.average)

    def _state(self):
        return self.flat, self.target, self.exp_avg, self.exp_avg_sq, self.step

    def _compiled(self, batch: dict[str, torch.Tensor]):
        """Compile on the first call (timed); on any failure, go on eagerly with one warning line."""
        self._compile_pending = False
        _prepare_compile()
        t0 = time.perf_counter()
        try:
            fn = torch.compile(self._eager, dynamic=False)
            out = fn(*self._state(), batch)
        except Exception as err:  # noqa: BLE001 - any compiler failure falls back to the same function, eager
            self._compile_failed = True  # the target values then stay eager too
            _compile_warning(err)
            return None
        self.compile_seconds = time.perf_counter() - t0
        self._fn = fn
        return out

    def update(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        out = self._compiled(batch) if self._compile_pending else None
        if out is None:
            out = self._fn(*self._state(), batch)
        self.flat, self.target, self.exp_avg, self.exp_avg_sq, self.step, loss, max_q, self.td_error = out
        if self.average is not None:
            self.average = torch.lerp(self.average, self.flat, 1.0 - self.cfg.average)
        self.updates = [u + 1 for u in self.updates]
        due = self._copied()
        if any(due):  # here, not in the compiled step: the other updates neither read nor write the target
            self.target = torch.where(torch.tensor(due, device=self.flat.device).unsqueeze(1), self.flat, self.target)
        return loss, max_q

    # -- one member's state, for its own checkpoint -----------------------------------------------------------
    def member_state_dict(self, k: int) -> dict:
        state = {"params": self.flat[k].clone(), "target": self.target[k].clone(), "exp_avg": self.exp_avg[k].clone(),
                 "exp_avg_sq": self.exp_avg_sq[k].clone(), "step": float(self.step[k]),
                 "updates": self.updates[k], "names": self.layout.names}
        if self.average is not None:
            state["average"] = self.average[k].clone()
        return state

    def load_member_state_dict(self, k: int, state: dict) -> None:
        if state["names"] != self.layout.names or state["params"].shape != self.flat[k].shape:
            raise ValueError("the checkpoint's network differs from this run's: resume with the same algo settings")
        for name in ("flat", "target", "exp_avg", "exp_avg_sq"):
            getattr(self, name)[k] = state["params" if name == "flat" else name].to(self.flat.device)
        if self.average is not None:  # the run's config, checked on resume, says it kept one
            self.average[k] = state["average"].to(self.flat.device)
        self.step[k] = state["step"]
        self.updates[k] = int(state["updates"])
