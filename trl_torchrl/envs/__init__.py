"""Environments: `make_env` builds the intersection for a driving task as a TorchRL env."""

from __future__ import annotations

import functools
import importlib
import os
import signal
import sys
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch
from torchrl.envs import Compose, EnvBase, ParallelEnv, RewardSum, StepCounter, TransformedEnv

from trl_torchrl.envs.contract import check_seed, is_whole
from trl_torchrl.envs.highway import ACTIONS, TASKS
from trl_torchrl.envs.intersection import INFO_KEYS, IntersectionEnv, episode_decisions, episode_seed, highway_config
from trl_torchrl.envs.paper import features_range
from trl_torchrl.envs.transforms import TimeLeft, VelocityChange

KERNELS: tuple[str, ...] = ("auto", "numba", "torch")  # the batched backend's frame loops (`batched/sim.py`)

__all__ = ["ACTIONS", "BACKENDS", "INFO_KEYS", "KERNELS", "TASKS", "Backend", "IntersectionEnv", "episode_seed",
           "get_backend", "highway_config", "make_env", "worker_env_fns"]


def _worker_env(task: str, action: str, seed: int | None, overrides: dict, parent: int) -> IntersectionEnv:
    # One BLAS/OpenMP thread per worker: on a small machine the workers otherwise fight over the cores.
    torch.set_num_threads(1)
    if os.getpid() != parent:  # a worker: ParallelEnv also builds one in `parent` (pid), for its specs
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's, which stops the workers
    sys.setswitchinterval(5e-4)  # the scene prefetch thread hands the interpreter back within 0.5 ms
    return IntersectionEnv(task, action=action, seed=seed, prefetch=True, **overrides)


class IntersectionParallelEnv(ParallelEnv):
    """ParallelEnv whose worker failures surface as one clear error (the worker's own traceback, printed above it,
    names the scene seed); the surviving workers are shut down, so nothing hangs or lingers."""

    def _guard(self, fn, *args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (EOFError, BrokenPipeError, ConnectionError, RuntimeError) as err:
            try:
                self._shutdown_workers()
            except RuntimeError:  # it reports the dead worker again
                pass
            raise RuntimeError(
                f"a worker of the parallel {self._task!r} env failed (worker stream seeds {self._worker_seeds}); "
                f"its traceback above names the scene seed to replay with make_env({self._task!r}, seed=...): "
                f"{type(err).__name__}: {err}"
            ) from err

    def _step(self, tensordict):
        return self._guard(super()._step, tensordict)

    def _reset(self, tensordict, **kwargs):
        return self._guard(super()._reset, tensordict, **kwargs)

    def step_and_maybe_reset(self, tensordict):
        # One message per worker that steps and, if done, resets in the worker: a reset then overlaps the other
        # workers' steps instead of running alone after them (ParallelEnv's pipe mode otherwise resets separately;
        # same transitions, checked in tests/test_env.py).
        return self._guard(self._step_and_maybe_reset_no_buffers, tensordict)


def worker_seeds(seed: int | None, num_workers: int) -> list[int | None]:
    """Distinct, reproducible stream seeds for the workers of a parallel env."""
    check_seed(seed)
    if seed is None:
        return [None] * num_workers
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(num_workers)]


def make_env(
    task: str,
    *,
    seed: int | None = None,
    num_workers: int = 1,
    device: str | torch.device = "cpu",
    action: str = "accel",
    render_mode: str | None = None,
    backend: str = "highway",
    batch_size: int = 1,
    kernel: str = "auto",
    time_feature: bool = False,
    velocity_change: bool = False,
    version: str = "v0",
    **overrides: Any,
) -> EnvBase:
    """The intersection for `task` ("left", "straight", "right") as a TorchRL env.

    `action` picks the action space ("accel": the paper's {-5, 0, +5} m/s^2, "meta": highway-env's
    SLOWER/IDLE/FASTER); `overrides` go to the highway-env config (e.g. `spawn_probability=0.3`, `duration=20`).
    `version` is highway-env's intersection: "v0" (the paper's) or "v2" (other vehicles also look for their front
    vehicle on connected lanes; `paper.VERSIONS`), on either backend.
    `num_workers > 1` steps that many scenes in as many processes (batch size `[num_workers]`). The env carries
    `episode_reward` (RewardSum) and `step_count` (StepCounter). `time_feature=True` adds the fraction of the
    episode left as one more observation feature (`TimeLeft`; not in the paper); `velocity_change=True` each vehicle's
    change of velocity since the previous decision as two more (`VelocityChange`, before the clock's column).

    `backend="batched"` steps `batch_size` scenes at once on `device` (`trl_torchrl.envs.batched`, batch size
    `[batch_size]`, finished scenes reset on their own; `kernel=` "numba", "torch" or "auto", the default: numba on
    CPU); `backend="highway"` (default) is the reference.
    """
    base = get_backend(backend).env(task, seed=seed, num_workers=num_workers, device=device, action=action,
                                    render_mode=render_mode, batch_size=batch_size, kernel=kernel, version=version,
                                    **overrides)
    return TransformedEnv(base, _transforms(task, action, time_feature, velocity_change, overrides))


def _highway_env(task: str, *, seed: int | None, num_workers: int, device: str | torch.device, action: str,
                 render_mode: str | None, batch_size: int, kernel: str, **overrides: Any) -> EnvBase:
    if batch_size != 1:
        raise ValueError("batch_size is for backend='batched'; the highway backend batches with num_workers")
    if kernel != "auto":
        raise ValueError("kernel picks the batched backend's frame loop: pass backend='batched' or drop kernel")
    highway_config(task, action, **overrides)  # fail fast, before any worker starts
    if num_workers < 1:
        raise ValueError(f"num_workers must be >= 1, got {num_workers}")
    if num_workers == 1:
        return IntersectionEnv(task, action=action, seed=seed, render_mode=render_mode, device=device, **overrides)
    if render_mode is not None:
        raise ValueError("render_mode needs num_workers=1 (frames come from one scene)")
    seeds = worker_seeds(seed, num_workers)
    base = IntersectionParallelEnv(
        num_workers,
        [functools.partial(_worker_env, task, action, s, overrides, os.getpid()) for s in seeds],
        device=device,
        num_threads=1,
        mp_start_method="fork",
        # Without buffers the parent blocks on the pipes; with them it spin-polls shared memory, which takes a
        # whole core away from the workers on a small machine (results/README.md, Speed).
        use_buffers=False,
    )
    base._task, base._worker_seeds = task, seeds
    return base


def _batched_env(task: str, *, seed: int | None, num_workers: int, device: str | torch.device, action: str,
                 render_mode: str | None, batch_size: int, kernel: str, **overrides: Any) -> EnvBase:
    if num_workers != 1:
        raise ValueError("backend='batched' takes batch_size=B instead of num_workers")
    if render_mode is not None:
        raise ValueError("the batched simulator does not render: use make_env(..., backend='highway', "
                         f"render_mode={render_mode!r}) to watch an episode")
    if "threads" in overrides:
        raise ValueError("threads= is the Gymnasium batched envs'; a TorchRL env's numba kernel runs on "
                         "torch.get_num_threads() threads (set them with torch.set_num_threads)")
    from trl_torchrl.envs.batched import BatchedIntersectionEnv  # torch-only; imported when asked for

    return BatchedIntersectionEnv(task, action=action, batch_size=batch_size, seed=seed, device=device,
                                  kernel=kernel, **overrides)


def _lazy(module: str, name: str) -> Callable[..., Any]:
    """`module.name`, imported on the first call: the Gymnasium layers import this package themselves."""

    def build(*args: Any, **kwargs: Any) -> Any:
        return getattr(importlib.import_module(module), name)(*args, **kwargs)

    return build


@dataclass(frozen=True)
class Backend:
    """One simulator behind the env contract (`contract.py`), as each entry point builds it."""

    env: Callable[..., EnvBase]  # make_env's env, before the shared transforms
    gym: Callable[..., Any]  # gymnasium.make's env: (task, action=, render_mode=, **kwargs)
    vector: Callable[..., Any] | None = None  # gymnasium.make_vec's native VectorEnv, where the backend has one


# The backends by name: every entry point (make_env, the Gymnasium ones, the config's checks) dispatches through here.
BACKENDS: dict[str, Backend] = {
    "highway": Backend(env=_highway_env, gym=_lazy("trl_torchrl.envs.gym", "highway_gym_env")),
    "batched": Backend(env=_batched_env, gym=_lazy("trl_torchrl.envs.batched.gym", "BatchedGymEnv"),
                       vector=_lazy("trl_torchrl.envs.batched.gym", "IntersectionVectorEnv")),
}


def get_backend(name: str) -> Backend:
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}: valid backends are {', '.join(BACKENDS)}")
    return BACKENDS[name]


def worker_env_fns(task: str, *, seed: int | None = None, num_workers: int = 2, action: str = "accel",
                   time_feature: bool = False, velocity_change: bool = False, **overrides: Any) -> list:
    """One env factory per worker, for collectors that step each worker on its own (TorchRL's
    `MultiAsyncCollector`): worker i gets the scene stream `worker_seeds(seed, num_workers)[i]`, as in
    `make_env(..., num_workers=num_workers)`, but no worker waits for the others."""
    highway_config(task, action, **overrides)  # fail fast, before any worker starts
    if not is_whole(num_workers, 1):
        raise ValueError(f"num_workers must be a whole number >= 1, got {num_workers!r}")
    return [functools.partial(_async_worker_env, task, action, s, time_feature, velocity_change, overrides,
                              os.getpid()) for s in worker_seeds(seed, num_workers)]


def _async_worker_env(task: str, action: str, seed: int | None, time_feature: bool, velocity_change: bool,
                      overrides: dict, parent: int) -> EnvBase:
    return TransformedEnv(_worker_env(task, action, seed, overrides, parent),
                          _transforms(task, action, time_feature, velocity_change, overrides))


# A vehicle seen a decision before is matched within this distance of where it was heading (`VelocityChange`):
# braking at 5 m/s^2 for 1 s ends 2.5 m short of it, and vehicles in a queue stand more than 5 m apart.
MATCH_RADIUS_M = 4.0


def _transforms(task: str, action: str, time_feature: bool, velocity_change: bool, overrides: dict) -> Compose:
    transforms = [StepCounter(), RewardSum()]
    config = highway_config(task, action, **overrides) if time_feature or velocity_change else {}
    if velocity_change:
        (xl, xh), (yl, yh), (vxl, vxh), (vyl, vyh) = features_range(config["observation"]["features_range"])
        dt = 1.0 / config["policy_frequency"]
        transforms.insert(0, VelocityChange(step=(dt * (vxh - vxl) / (xh - xl), dt * (vyh - vyl) / (yh - yl)),
                                            radius=2 * MATCH_RADIUS_M / (xh - xl)))
    if time_feature:
        transforms.append(TimeLeft(episode_decisions(config)))
    return Compose(*transforms)
