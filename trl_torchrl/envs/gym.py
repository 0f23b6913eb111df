"""Gymnasium entry points of `trl_torchrl/Intersection-v0` and `-v2` (registered by `import trl_torchrl`).

    gymnasium.make("trl_torchrl/Intersection-v0", task="left")                      # highway-env, the reference
    gymnasium.make("trl_torchrl/Intersection-v0", task="left", backend="batched")   # one batched-simulator scene
    gymnasium.make_vec("trl_torchrl/Intersection-v0", num_envs=1024, task="left")   # the batched simulator
    gymnasium.make("trl_torchrl/Intersection-v2", task="left")                      # highway-env's intersection-v2

The versions mirror highway-env's: v0 is `intersection-v0`, the paper's; v2 is `intersection-v2`, where other
vehicles also find their front vehicle on connected lanes (`paper.VERSIONS`). The id names the version, in both
backends. v0 stays the paper's env and `make_env`'s default, so `import trl_torchrl` silences the one warning
Gymnasium's `make` gives for it (that a newer version exists).

`backend=` is a keyword of the env: `make` defaults to "highway"; `make_vec` with the vector entry point (its
default mode) is the batched simulator ("batched", the only value it takes), and `vectorization_mode="sync"` or
`"async"` steps `num_envs` envs of `make` (highway-env by default) instead. Every env takes `task` ("left",
"straight", "right"), `action` ("accel": the paper's {-5, 0, +5} m/s^2; "meta": SLOWER/IDLE/FASTER) and highway-env
config overrides (e.g. `duration=20`), as `make_env` does; the batched ones also `kernel`, `device` and `threads`
(the numba kernel's). Every step's info has `crashed`, `arrived` (at the task's own exit), `success` (arrived, not
crashed), `speed` and `distance`. `time_feature=True` adds the clock as `make_env(time_feature=True)` does, one more
feature column: the observation [15, 6] that the default recipe's networks (and the zoo's attention agents) read.
"""

from __future__ import annotations

import numbers
from typing import Any, Callable

import gymnasium
import numpy as np

from trl_torchrl.envs import BACKENDS, get_backend
from trl_torchrl.envs.highway import TaskIntersectionEnv
from trl_torchrl.envs.intersection import check_action, check_render_mode, episode_decisions, highway_config

ENV_ID = "trl_torchrl/Intersection-v0"
BATCHED_KEYWORDS = ("kernel", "device", "dtype", "threads")  # the batched envs' own, not highway-env config keys
ENV_IDS: dict[str, str] = {"v0": ENV_ID, "v2": "trl_torchrl/Intersection-v2"}  # by `paper.VERSIONS` name


class HighwayIntersectionEnv(TaskIntersectionEnv):
    """The highway backend's env with `success` in its info, as the batched envs report it, and the observation
    space bounded to [-1, 1] where the config normalises and clips the features (highway-env declares it
    unbounded; the batched simulator always normalises and clips)."""

    def define_spaces(self) -> None:
        super().define_spaces()
        obs = self.observation_type
        if getattr(obs, "normalize", False) and getattr(obs, "clip", False):
            self.observation_space = gymnasium.spaces.Box(-1.0, 1.0, shape=self.observation_space.shape,
                                                          dtype=np.float32)

    def step(self, action):
        check_action(int(action), int(self.action_space.n))
        return super().step(action)

    def _info(self, obs, action=None) -> dict:
        info = super()._info(obs, action)
        info["success"] = bool(info["arrived"] and not info["crashed"])
        return info


def highway_gym_env(task: str, action: str = "accel", render_mode: str | None = None,
                    **kwargs: Any) -> HighwayIntersectionEnv:
    """The highway backend's Gymnasium env (its entry in `BACKENDS`)."""
    for key in BATCHED_KEYWORDS:
        if key in kwargs:
            raise ValueError(f"{key}= is for backend='batched'")
    check_render_mode(render_mode)
    return HighwayIntersectionEnv(config=highway_config(task, action, **kwargs), render_mode=render_mode)


class TimeLeftObservation(gymnasium.ObservationWrapper):
    """The clock of `make_env(time_feature=True)` (`transforms.TimeLeft`) on a Gymnasium env: the fraction of the
    episode left, 1 - decisions / `horizon`, as one more feature column, on the ego's row (the others 0)."""

    def __init__(self, env: gymnasium.Env, horizon: int) -> None:
        super().__init__(env)
        self.horizon, self.decisions = horizon, 0
        self.observation_space = with_clock_space(env.observation_space)

    def reset(self, **kwargs: Any):
        self.decisions = 0
        return super().reset(**kwargs)

    def step(self, action):
        self.decisions += 1  # before the observation is read
        return super().step(action)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return with_time_left(observation, np.array(self.decisions), self.horizon)


class TimeLeftVectorObservation(gymnasium.vector.VectorWrapper):
    """`TimeLeftObservation` for the batched VectorEnv: each sub-env's own clock, restarted at its reset step
    (NEXT_STEP autoreset: the step after the one that ended it)."""

    def __init__(self, env: gymnasium.vector.VectorEnv, horizon: int) -> None:
        super().__init__(env)
        self.horizon = horizon
        self.decisions = np.zeros(env.num_envs, dtype=np.int64)
        self.ended = np.zeros(env.num_envs, dtype=bool)
        self.single_observation_space = with_clock_space(env.single_observation_space)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, env.num_envs)

    def reset(self, *, seed=None, options=None):
        mask = (options or {}).get("reset_mask")
        mask = np.ones(self.num_envs, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        obs, infos = self.env.reset(seed=seed, options=options)
        self.decisions[mask], self.ended[mask] = 0, False
        return with_time_left(obs, self.decisions, self.horizon), infos

    def step(self, actions):
        obs, reward, terminated, truncated, infos = self.env.step(actions)
        self.decisions = np.where(self.ended, 0, self.decisions + 1)
        self.ended = terminated | truncated
        return with_time_left(obs, self.decisions, self.horizon), reward, terminated, truncated, infos


def with_clock_space(space: gymnasium.spaces.Box) -> gymnasium.spaces.Box:
    """`space` [rows, features] with the clock's column, which lies in [0, 1]."""
    column = np.zeros((*space.shape[:-1], 1), dtype=space.dtype)
    return gymnasium.spaces.Box(np.concatenate([space.low, column], -1), np.concatenate([space.high, column + 1], -1),
                                dtype=space.dtype)


def with_time_left(observation: np.ndarray, decisions: np.ndarray, horizon: int) -> np.ndarray:
    """`observation` [..., rows, features] with the clock column: 1 - decisions / horizon (clipped to [0, 1]) on
    row 0 of each scene (`decisions` [...]), 0 on the other rows."""
    column = np.zeros((*observation.shape[:-1], 1), dtype=np.float32)
    # in float32, as TimeLeft's torch arithmetic: the same bits, so a network reads what it was trained on
    left = np.float32(1.0) - np.asarray(decisions, dtype=np.float32) / np.float32(horizon)
    column[..., 0, 0] = np.clip(left, np.float32(0.0), np.float32(1.0))
    return np.concatenate([observation, column], axis=-1)


def _clock(task: str, action: str, version: str, time_feature: bool, kwargs: dict) -> int | None:
    """The horizon of the clock `time_feature` asks for (None: no clock), from the env's config."""
    if kwargs.pop("velocity_change", False):
        raise ValueError("velocity_change is a TorchRL transform (trl_torchrl.envs.make_env(..., "
                         "velocity_change=True)), not one of the Gymnasium envs")
    if not isinstance(time_feature, bool):
        raise ValueError(f"time_feature must be True or False, got {time_feature!r}")
    if not time_feature:
        return None
    overrides = {k: v for k, v in kwargs.items() if k not in BATCHED_KEYWORDS}
    horizon = episode_decisions(highway_config(task, action, version, **overrides))
    if horizon < 1:
        raise ValueError(f"time_feature=True needs episodes of at least one decision: duration x policy_frequency is "
                         f"{horizon}")
    return horizon


def make_gym_env(task: str = "left", backend: str = "highway", action: str = "accel",
                 render_mode: str | None = None, version: str = "v0", time_feature: bool = False,
                 **kwargs: Any) -> gymnasium.Env:
    """`gymnasium.make`'s env: highway-env's intersection `version` for `task`, or (`backend="batched"`) one scene
    of the batched simulator (which takes `kernel`, `device`, `dtype` and `threads` in `kwargs`); `time_feature`:
    with the clock (`TimeLeftObservation`)."""
    horizon = _clock(task, action, version, time_feature, kwargs)
    env = get_backend(backend).gym(task, action=action, render_mode=render_mode, version=version, **kwargs)
    return env if horizon is None else TimeLeftObservation(env, horizon)


def make_vector_env(num_envs: int = 1, task: str = "left", backend: str = "batched", action: str = "accel",
                    version: str = "v0", time_feature: bool = False, **kwargs: Any) -> gymnasium.vector.VectorEnv:
    """`gymnasium.make_vec`'s vector env: `num_envs` scenes of the batched simulator's intersection `version` in
    one VectorEnv; `time_feature`: with each scene's clock (`TimeLeftVectorObservation`)."""
    horizon = _clock(task, action, version, time_feature, kwargs)
    vector = get_backend(backend).vector
    if vector is None:
        native = ", ".join(name for name, b in BACKENDS.items() if b.vector is not None)
        raise ValueError(f"make_vec's vector entry point is the {native} simulator, not backend={backend!r}: pass "
                         "vectorization_mode='sync' or 'async' for highway-env sub-envs")
    if not isinstance(num_envs, numbers.Integral) or num_envs < 1:  # here the caller's own name for it is known
        raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
    envs = vector(num_envs, task=task, action=action, version=version, **kwargs)
    return envs if horizon is None else TimeLeftVectorObservation(envs, horizon)


def _of_version(make: Callable[..., Any], version: str) -> Callable[..., Any]:
    """`make` as the entry point of the id of `version`: the id fixes the version."""

    def entry(*args: Any, **kwargs: Any) -> Any:
        if "version" in kwargs:
            others = " or ".join(ENV_IDS[v] for v in ENV_IDS if v != version)
            raise ValueError(f"{ENV_IDS[version]} is intersection-{version}; make {others} for another version "
                             "instead of passing version=")
        return make(*args, version=version, **kwargs)

    return entry


# the registered entry points (`trl_torchrl/__init__.py`), one pair per id
gym_env_v0, vector_env_v0 = _of_version(make_gym_env, "v0"), _of_version(make_vector_env, "v0")
gym_env_v2, vector_env_v2 = _of_version(make_gym_env, "v2"), _of_version(make_vector_env, "v2")
