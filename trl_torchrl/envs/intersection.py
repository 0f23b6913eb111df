"""The intersection as a TorchRL env: specs, the paper's extra keys and per-episode seeding."""

from __future__ import annotations

import copy
import math
import numbers
import threading
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from trl_torchrl.envs.contract import INFO_KEYS, IntersectionContract  # noqa: F401 (INFO_KEYS: re-exported)
from trl_torchrl.envs.contract import check_construction, is_whole
from trl_torchrl.envs.highway import TASKS, TaskIntersectionEnv
from trl_torchrl.envs.paper import ACTION_CONFIGS, ACTIONS, VERSIONS


def episode_seed(seed: int, episode: int) -> int:
    """The scene seed of episode `episode` of a stream seeded `seed`: each episode is reproducible on its own, so a
    run can resume at an episode boundary and evaluation can replay a fixed set of scenes."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


# The numeric highway-env settings the trainer exposes (`env.<key>`): (test, the bound as an error states it), each
# test false for NaN. Checked here, so that a Gymnasium user's bad value fails at make, not deep in a step.
SETTING_BOUNDS: dict[str, tuple[Any, str]] = {
    "duration": (lambda v: 0 < v < math.inf, "> 0, finite"), "simulation_frequency": (lambda v: v >= 1, ">= 1"),
    "spawn_probability": (lambda v: 0 <= v <= 1, "in [0, 1]"), "initial_vehicle_count": (lambda v: v >= 0, ">= 0"),
}
WHOLE_SETTINGS = ("simulation_frequency", "initial_vehicle_count")


def check_setting(key: str, value: Any) -> None:
    """A ValueError naming `key`'s bound where `value` is not a number within it (SETTING_BOUNDS)."""
    ok, bound = SETTING_BOUNDS[key]
    kind = numbers.Integral if key in WHOLE_SETTINGS else numbers.Real
    if isinstance(value, bool) or not isinstance(value, kind) or not ok(value):
        whole = "a whole number" if key in WHOLE_SETTINGS else "a number"
        raise ValueError(f"{key} must be {whole} {bound}, got {value!r}")


def episode_decisions(config: Mapping[str, Any]) -> int:
    """The decisions of an episode that runs to its time limit (the clock's horizon): duration x policy frequency."""
    return round(config["duration"] * config["policy_frequency"])


def check_observation(observation: Any) -> None:
    """A ValueError naming the fix where an `observation` override leaves highway-env's Kinematics rows, which both
    backends, the TorchRL contract and the networks read, or asks for no rows."""
    if not isinstance(observation, Mapping):
        raise ValueError(f"observation must be a dict of Kinematics settings, e.g. {{'vehicles_count': 8}}; got "
                         f"{observation!r}")
    if observation.get("type", "Kinematics") != "Kinematics":
        raise ValueError(f"observation type {observation['type']!r}: this env observes highway-env's Kinematics "
                         "rows (the paper's); its keys (vehicles_count, features, see_behind, ...) may change")
    count = observation.get("vehicles_count", 1)
    if not is_whole(count, 1):
        raise ValueError(f"observation vehicles_count must be a whole number >= 1 (the ego's row included), got "
                         f"{count!r}")


def check_render_mode(render_mode: str | None) -> None:
    """A ValueError naming highway-env's render modes where `render_mode` is none of them (highway-env asserts)."""
    modes = TaskIntersectionEnv.metadata["render_modes"]
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode={render_mode!r}: highway-env renders {' or '.join(map(repr, modes))}")


def check_action(action: int, n: int) -> None:
    """A ValueError where `action` is not an index of the `n` actions (torch and numpy would wrap a negative one)."""
    if not 0 <= action < n:
        raise ValueError(f"action {action} is not one of the env's {n} actions: give an index in [0, {n})")


def highway_config(task: str, action: str = "accel", version: str = "v0", **overrides: Any) -> dict:
    """The full highway-env config for `task`, `action` and highway-env's intersection `version` ("v0", the
    paper's, or "v2": `paper.VERSIONS`), with `overrides` applied; bad names fail here."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}: valid tasks are {', '.join(TASKS)}")
    if action not in ACTIONS:
        raise ValueError(f"unknown action space {action!r}: valid action spaces are {', '.join(ACTIONS)}")
    if version not in VERSIONS:
        raise ValueError(f"unknown intersection version {version!r}: valid versions are {', '.join(VERSIONS)}")
    config = copy.deepcopy(TaskIntersectionEnv.default_config())
    unknown = sorted(set(overrides) - set(config))
    if unknown:
        raise ValueError(
            f"unknown highway-env config key(s) {', '.join(unknown)}: valid keys are {', '.join(sorted(config))}"
        )
    for key in SETTING_BOUNDS:
        if key in overrides:
            check_setting(key, overrides[key])
    for key in ("destination", "action"):
        if key in overrides:
            raise ValueError(f"config key {key!r} is set by make_env: pass task=... / action=... instead")
    clash = sorted(set(overrides) & set(VERSIONS[version]))
    if clash:
        raise ValueError(f"config key {clash[0]!r} is set by the intersection version: pass version='v2' (or 'v0') "
                         "instead")
    overrides = copy.deepcopy(overrides)
    if "observation" in overrides:  # merged into the paper's, so that one key (e.g. see_behind) can change alone
        check_observation(overrides["observation"])
        overrides["observation"] = {**config["observation"], **overrides["observation"]}
    config.update(overrides)
    config.update(VERSIONS[version])
    config["destination"] = TASKS[task]
    config["action"] = dict(ACTION_CONFIGS[action])
    return config


class ScenePrefetcher:
    """Builds the next episode's scene in a second highway-env instance, on a thread that runs only while the
    owner waits for work (it pauses at every simulation frame while the owner steps). A highway-env reset
    simulates 3 s of traffic before the first decision; in a parallel env's lock step a worker that resets stalls
    the others, unless its scene was built while it waited for them."""

    def __init__(self, config: dict) -> None:
        self.env = TaskIntersectionEnv(config=config)
        self.idle = threading.Event()  # set while the owner waits: the background reset may run
        self.idle.set()
        self._finished = threading.Event()
        self._finished.set()
        self._seed: int | None = None
        self._result: tuple | None = None
        self._error: BaseException | None = None

    def start(self, seed: int) -> None:
        self._seed, self._result, self._error = seed, None, None
        self._finished.clear()
        self.env.frame_hook = self.idle.wait
        threading.Thread(target=self._build, daemon=True).start()

    def _build(self) -> None:
        try:
            self._result = self.env.reset(seed=self._seed)
        except BaseException as err:  # re-raised in the owner's thread by take()
            self._error = err
        finally:
            self._finished.set()

    def take(self, seed: int) -> tuple | None:
        """(gym env, obs, info) of the scene `seed` if that is the one built (waiting for it), else None."""
        self.idle.set()
        self._finished.wait()
        if self._error is not None:
            raise self._error
        if self._seed != seed or self._result is None:
            return None
        self.env.frame_hook = None
        return self.env, *self._result

    def wait(self) -> None:
        self.idle.set()
        self._finished.wait()


class IntersectionEnv(IntersectionContract):
    """One highway-env intersection scene per env, stepped once per decision (1 s).

    Seeding: `set_seed(s)` starts the episode stream `s`; the k-th reset after it replays the scene
    `episode_seed(s, k)`. `episodes_started` is the position in that stream (part of a trainer checkpoint).
    """

    def __init__(
        self,
        task: str,
        action: str = "accel",
        seed: int | None = None,
        render_mode: str | None = None,
        device: str | torch.device = "cpu",
        prefetch: bool = False,
        **overrides: Any,
    ) -> None:
        check_construction(seed, device)
        check_render_mode(render_mode)
        config = highway_config(task, action, **overrides)
        super().__init__(device=device, batch_size=torch.Size([]))
        self.task, self.action_space_name = task, action
        self.gym_env = TaskIntersectionEnv(config=config, render_mode=render_mode)  # its __init__ builds the spaces
        self._set_specs(self.gym_env.observation_space.shape, int(self.gym_env.action_space.n))
        self._seed = int(np.random.SeedSequence().generate_state(1)[0]) if seed is None else int(seed)
        self.episodes_started = 0
        self._scene_seed: int | None = None
        self._t = 0
        # prefetch: the next episode's scene is built in the background (parallel-env workers; same scenes)
        self._prefetch = ScenePrefetcher(config) if prefetch and render_mode is None else None

    # -- EnvBase API ---------------------------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        check_construction(seed, self.device)
        self._seed = int(np.random.SeedSequence().generate_state(1)[0]) if seed is None else int(seed)
        self.episodes_started = 0

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self._scene_seed = episode_seed(self._seed, self.episodes_started)
        self.episodes_started += 1
        self._t = 0
        if self._prefetch is None:
            obs, info = self.gym_env.reset(seed=self._scene_seed)
            return self._to_td(obs, info, done=False, terminated=False, truncated=False)
        built = self._prefetch.take(self._scene_seed)  # None after a reseed: another scene was built
        self._prefetch.idle.clear()
        if built is None:
            obs, info = self.gym_env.reset(seed=self._scene_seed)
        else:
            env, obs, info = built
            self._prefetch.env, self.gym_env = self.gym_env, env
        self._prefetch.start(episode_seed(self._seed, self.episodes_started))
        td = self._to_td(obs, info, done=False, terminated=False, truncated=False)
        self._prefetch.idle.set()
        return td

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self._prefetch is None:
            return self._step_scene(tensordict)
        self._prefetch.idle.clear()  # the background reset pauses at its next frame
        try:
            return self._step_scene(tensordict)
        finally:
            self._prefetch.idle.set()

    def _step_scene(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = int(tensordict.get("action"))
        check_action(action, int(self.action_spec.space.n))
        try:
            obs, reward, terminated, truncated, info = self.gym_env.step(action)
        except Exception as err:
            raise RuntimeError(
                f"highway-env failed at step {self._t} of task {self.task!r}, scene seed {self._scene_seed} "
                f"(stream seed {self._seed}, episode {self.episodes_started - 1}): {type(err).__name__}: {err}"
            ) from err
        self._t += 1
        return self._to_td(obs, info, done=terminated or truncated, terminated=terminated, truncated=truncated,
                           reward=reward)

    def _to_td(self, obs, info: dict, **flags) -> TensorDict:
        crashed, arrived = bool(info["crashed"]), bool(info["arrived"])
        scene = {"crashed": crashed, "arrived": arrived, "success": arrived and not crashed, "speed": info["speed"],
                 "distance": info["distance"]}
        return self._output(obs, scene, **flags)

    def render(self) -> np.ndarray | None:
        """The current frame (an RGB array with `render_mode="rgb_array"`)."""
        return self.gym_env.render()

    def close(self, *, raise_if_closed: bool = True) -> None:
        if self._prefetch is not None:
            self._prefetch.wait()
            self._prefetch.env.close()
        self.gym_env.close()
        super().close(raise_if_closed=raise_if_closed)
