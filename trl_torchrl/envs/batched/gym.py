"""The batched simulator for Gymnasium users: a native `gymnasium.vector.VectorEnv` over B scenes, and a
one-scene `gymnasium.Env`, both on `BatchedIntersectionEnv` (its scene pool, seeding and specs).

Observations are numpy float32 `[num_envs, vehicles_count, 5]` (presence, x, y, vx, vy, as highway-env's Kinematics
observation, in [-1, 1]); actions are integers. `infos` carry `crashed`, `arrived`, `success`, `speed`
and `distance` per sub-env (with Gymnasium's `_key` masks, all true: every sub-env reports every key).

Autoreset is Gymnasium 1.x's NEXT_STEP: the step that ends sub-env i returns its final observation; the next step
resets it, ignores its action and returns the new episode's first observation with reward 0 and no done flag.

Seeding: `reset(seed=s)` gives sub-env i the seed `s + i` (as Gymnasium's `SyncVectorEnv` does); a list gives each
sub-env its own. A sub-env seeded `s` plays the episodes of `gymnasium.make(..., backend="batched")` reset with
`seed=s`, whatever `num_envs` and whatever the other sub-envs do; `reset()` without a seed moves every sub-env to
the next episode of its stream.
"""

from __future__ import annotations

import contextlib
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from tensordict import TensorDict

from trl_torchrl.envs.batched.env import BatchedIntersectionEnv
from trl_torchrl.envs.contract import INFO_KEYS, check_seed


def _spaces(env: BatchedIntersectionEnv) -> tuple[spaces.Box, spaces.Discrete]:
    # the highway backend's spaces (`envs/gym.py`), so that a policy built for one backend's env fits the other's;
    # the features are normalised and clipped to [-1, 1], presence is 0 or 1
    obs = spaces.Box(-1.0, 1.0, shape=(env.cfg.vehicles_count, 5), dtype=np.float32)
    return obs, spaces.Discrete(int(env.action_spec.n))


class IntersectionVectorEnv(VectorEnv):
    """`num_envs` intersection scenes of `task` stepped at once by the batched simulator (see the module docstring;
    `action`, `kernel`, `device`, `dtype` and the highway-env `overrides` as in `make_env(backend="batched")`).

    With the numba kernel, `threads` sets its threads (None: `torch.get_num_threads()` at each call) and the torch
    ops around it run on one thread: they are small, and with more threads each one waits for all of them, which
    stalls whenever another process holds one of the cores."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, task: str = "left", action: str = "accel", kernel: str = "auto",
                 device: str | torch.device = "cpu", dtype: torch.dtype | None = None, threads: int | None = None,
                 render_mode: str | None = None, **overrides: Any) -> None:
        if render_mode is not None:
            raise ValueError("the batched simulator does not render: use gymnasium.make(..., backend='highway', "
                             f"render_mode={render_mode!r}) to watch an episode")
        self.env = BatchedIntersectionEnv(task, action=action, batch_size=num_envs, device=device, dtype=dtype,
                                          kernel=kernel, **overrides)
        self.num_envs = num_envs
        self.task = task
        self.render_mode = None
        self.single_observation_space, self.single_action_space = _spaces(self.env)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._built = np.zeros(num_envs, dtype=bool)  # the sub-envs reset at least once
        if threads is not None and threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        self.threads = threads

    @contextlib.contextmanager
    def _threads(self):
        sim, outer = self.env.sim, torch.get_num_threads()
        if sim.kernel != "numba" or outer == 1 and self.threads in (None, 1):
            yield
            return
        sim.kernel_threads = self.threads or outer
        torch.set_num_threads(1)
        try:
            yield
        finally:
            torch.set_num_threads(outer)

    # -- Gymnasium VectorEnv API -----------------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env, or those of `options["reset_mask"]` (a bool array, as `SyncVectorEnv` takes)."""
        n = self.num_envs
        mask = np.ones(n, dtype=bool)
        if options and options.get("reset_mask") is not None:
            mask = np.asarray(options["reset_mask"], dtype=bool).reshape(n)
        scenes = torch.from_numpy(np.flatnonzero(mask))
        if seed is not None:
            whole = isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
            if not whole and (isinstance(seed, (str, bytes)) or not hasattr(seed, "__len__")):
                raise ValueError(f"reset(seed=...) takes an int or a list of {n} seeds (one per sub-env), got "
                                 f"{seed!r}")
            seeds = [seed + i for i in range(n)] if whole else list(seed)
            for one in seeds:
                check_seed(one)
            if len(seeds) != n:
                raise ValueError(f"reset(seed=...) takes an int or {n} seeds (one per sub-env), got {len(seeds)}")
            if isinstance(seed, (int, np.integer)):
                self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(int(seed))
            self.env.seed_scenes(scenes, [seeds[i] for i in scenes.tolist()])
        with self._threads():
            td = self.env._reset(TensorDict({"_reset": torch.from_numpy(mask)}, batch_size=[n]))
        self._autoreset[mask] = False
        self._built[mask] = True
        return self._obs(td), self._infos(td)

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        actions = self.checked_actions(actions, f"{self.num_envs} integer actions in [0, {{n}}), one per sub-env",
                                       ((self.num_envs,),))
        with self._threads():
            return self._step(actions)

    def checked_actions(self, actions, what: str, shapes: tuple[tuple[int, ...], ...]) -> torch.Tensor:
        """`actions` as the simulator's [num_envs] int64 tensor; ResetNeeded before every sub-env has been reset
        (its scene is not built: a step would play an empty road), ValueError, saying `what` step() takes, for
        another shape (of `shapes`) or type (the range is the env's own check)."""
        if not self._built.all():
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        given, n = np.asarray(actions), int(self.single_action_space.n)
        if given.shape not in shapes or not np.issubdtype(given.dtype, np.integer):
            raise ValueError(f"step() takes {what.format(n=n)}; got "
                             f"{given.tolist() if given.size <= 8 else f'an array of shape {given.shape}'}")
        return torch.as_tensor(given, dtype=torch.int64).reshape(self.num_envs)

    def _step(self, actions: torch.Tensor) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        restart = self._autoreset
        if restart.any():
            # the scenes that ended at the last step are replaced by their next episode below, so this step's
            # outcome there is dropped: emptied, they cost the frame kernel nothing (it steps live vehicles only)
            self.env.sim.state.alive[torch.from_numpy(restart).to(self.env.device)] = False
        td = self.env._step(TensorDict({"action": actions}, batch_size=[self.num_envs]))
        reward = td.get("reward").reshape(-1).cpu().numpy().astype(np.float64)
        terminated = td.get("terminated").reshape(-1).cpu().numpy().copy()
        truncated = td.get("truncated").reshape(-1).cpu().numpy().copy()
        if restart.any():
            td = self.env._reset(TensorDict({"_reset": torch.from_numpy(restart)}, batch_size=[self.num_envs]))
            reward[restart], terminated[restart], truncated[restart] = 0.0, False, False
        self._autoreset = terminated | truncated
        return self._obs(td), reward, terminated, truncated, self._infos(td)

    def close_extras(self, **kwargs: Any) -> None:
        self.env.close(raise_if_closed=False)

    # -- outputs ---------------------------------------------------------------------------------------------------
    @staticmethod
    def _obs(td: TensorDict) -> np.ndarray:
        return td.get("observation").cpu().numpy()

    def _infos(self, td: TensorDict) -> dict[str, np.ndarray]:
        infos: dict[str, np.ndarray] = {}
        for k in INFO_KEYS:
            v = td.get(k).reshape(-1).cpu().numpy()
            infos[k] = v.astype(np.float64) if v.dtype == np.float32 else v
            infos[f"_{k}"] = np.ones(self.num_envs, dtype=bool)
        return infos


class BatchedGymEnv(gymnasium.Env):
    """One scene of the batched simulator as a `gymnasium.Env` (`gymnasium.make(..., backend="batched")`): the same
    observations, actions, rewards and info keys as the highway backend; reset(seed=s) replays scene 0 of
    `make_env(task, backend="batched", seed=s)`. No autoreset: call `reset()` after an episode ends."""

    metadata = {"render_modes": []}

    def __init__(self, task: str = "left", action: str = "accel", kernel: str = "auto",
                 device: str | torch.device = "cpu", dtype: torch.dtype | None = None, threads: int | None = None,
                 render_mode: str | None = None, **overrides: Any) -> None:
        self._vec = IntersectionVectorEnv(1, task=task, action=action, kernel=kernel, device=device, dtype=dtype,
                                          threads=threads, render_mode=render_mode, **overrides)
        self.task = task
        self.render_mode = None
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        obs, infos = self._vec.reset(seed=None if seed is None else [seed])
        return obs[0], self._info(infos)

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        action = self._vec.checked_actions(action, "an integer action in [0, {n})", ((), (1,)))
        with self._vec._threads():
            td = self._vec.env._step(TensorDict({"action": action}, batch_size=[1]))
        obs, infos = self._vec._obs(td), self._vec._infos(td)
        return (obs[0], float(td.get("reward").reshape(())), bool(td.get("terminated").reshape(())),
                bool(td.get("truncated").reshape(())), self._info(infos))

    def render(self) -> None:
        raise NotImplementedError("the batched simulator does not render: use gymnasium.make(..., "
                                  "backend='highway', render_mode='rgb_array') to watch an episode")

    @staticmethod
    def _info(infos: dict[str, np.ndarray]) -> dict[str, Any]:
        return {k: infos[k][0].item() for k in INFO_KEYS}

    def close(self) -> None:
        self._vec.close()
