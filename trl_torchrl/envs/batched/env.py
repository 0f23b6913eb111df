"""The batched simulator as a TorchRL env: batch size [B], the highway backend's specs and keys, partial resets.

Seeding: `set_seed(s)` gives scene b the stream key `mix(s, b)`; its k-th episode is the scene key
`mix(stream_b, k)`. A scene's episodes depend only on (s, b, k) and its own actions, not on the batch size or on
when the other scenes reset. `seed_scenes` gives chosen scenes the streams of seeds of their own (scene 0's
stream of each seed), as Gymnasium seeds sub-envs. `episodes_started` counts the episodes begun per scene.

`retry_failed = p` (a training curriculum; 0, the default, everywhere else): a scene whose episode ends without
success plays the same scene again with probability p (a counter-based draw, so a run stays reproducible), before
its stream goes on; the replays are not counted in the stream position (`episodes_started`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase

from trl_torchrl.envs.batched.dynamics import State, mix32
from trl_torchrl.envs.batched.sim import SimConfig, Simulator
from trl_torchrl.envs.contract import INFO_KEYS, IntersectionContract, check_construction, is_whole
from trl_torchrl.envs.intersection import check_action, highway_config
from trl_torchrl.envs.paper import VERSIONS, features_range

# highway-env config keys the batched backend follows; every other key must keep the paper's value.
SUPPORTED = ("duration", "simulation_frequency", "spawn_probability", "initial_vehicle_count", "collision_reward",
             "high_speed_reward", "arrived_reward", "reward_speed_range", "accelerations", "speed_range")


def sim_config(task: str, action: str, **overrides: Any) -> SimConfig:
    """The simulator config for a highway-backend config (validated by `highway_config`); settings the batched
    backend does not model fail here, by name."""
    config = highway_config(task, action, **overrides)
    default = highway_config(task, action)
    obs, obs0 = dict(config["observation"]), dict(default["observation"])
    # highway_config merges an observation override into the paper's; see_behind is highway-env's default there
    absolute = obs.pop("absolute", obs0.pop("absolute"))
    vehicles_count = obs.pop("vehicles_count", obs0.pop("vehicles_count"))
    see_behind = obs.pop("see_behind", obs0.pop("see_behind", False))
    versioned = {k for keys in VERSIONS.values() for k in keys}  # set by `version`, which the simulator follows
    unsupported = [k for k in config if k not in (*SUPPORTED, *versioned, "observation") and config[k] != default[k]]
    unsupported += [f"observation.{k}" for k in set(obs) | set(obs0) if obs.get(k) != obs0.get(k)]
    if unsupported:
        raise ValueError(f"the batched backend does not model {', '.join(sorted(unsupported))}: use "
                         f"backend='highway' for these (it follows {', '.join(SUPPORTED)}, observation.absolute, "
                         "observation.vehicles_count and observation.see_behind)")
    if config["policy_frequency"] != 1:
        raise ValueError("the batched backend makes one decision per second (policy_frequency 1)")
    version = next(v for v, keys in VERSIONS.items() if all(config[k] == x for k, x in keys.items()))
    return SimConfig(
        task=task, action=action, version=version, duration=float(config["duration"]),
        simulation_frequency=int(config["simulation_frequency"]),
        spawn_probability=float(config["spawn_probability"]),
        initial_vehicle_count=int(config["initial_vehicle_count"]), vehicles_count=int(vehicles_count),
        see_behind=bool(see_behind), absolute=bool(absolute),
        features_range=features_range(config["observation"]["features_range"]),
        accelerations=tuple(config["accelerations"]), speed_range=tuple(config["speed_range"]),
        target_speeds=tuple(config["action"].get("target_speeds", SimConfig.target_speeds)),
        collision_reward=float(config["collision_reward"]), high_speed_reward=float(config["high_speed_reward"]),
        arrived_reward=float(config["arrived_reward"]), reward_speed_range=tuple(config["reward_speed_range"]),
    )


def _seed_key(seed: int) -> int:
    """A 32-bit key from any Python int seed."""
    return int(np.random.SeedSequence(int(seed) % 2**128).generate_state(1)[0])


def _stream_key(scenes: torch.Tensor, seed_key) -> torch.Tensor:
    """The stream key of scene index `scenes` under a seed's 32-bit key."""
    return mix32(mix32(scenes + 0x51ED270B) ^ seed_key)


class BatchedIntersectionEnv(IntersectionContract):
    """B intersection scenes stepped at once (see `trl_torchrl.envs.batched`); `kernel` picks the frame loop and
    `dtype` the simulator state's precision (None: float64 with numba, float32 with torch; see `Simulator`).
    Observations, rewards and the extra keys are float32 either way."""

    def __init__(self, task: str, action: str = "accel", batch_size: int = 1, seed: int | None = None,
                 device: str | torch.device = "cpu", dtype: torch.dtype | None = None, max_vehicles: int = 32,
                 kernel: str = "auto", **overrides: Any) -> None:
        if not is_whole(batch_size, 1):
            raise ValueError(f"batch_size must be a whole number >= 1 (the scenes stepped at once), got {batch_size!r}")
        check_construction(seed, device)
        cfg = sim_config(task, action, **overrides)
        cfg.max_vehicles = max_vehicles
        super().__init__(device=device, batch_size=torch.Size([batch_size]))
        self.task, self.action_space_name, self.cfg = task, action, cfg
        self.sim = Simulator(cfg, batch_size, device=self.device, dtype=dtype, kernel=kernel)
        n_actions = len(cfg.accelerations) if action == "accel" else len(cfg.target_speeds)
        self._set_specs((cfg.vehicles_count, 5), n_actions)
        dev = self.device
        self._stream = torch.zeros(batch_size, dtype=torch.int64, device=dev)
        self._episodes = torch.zeros(batch_size, dtype=torch.int64, device=dev)
        self._last: dict[str, torch.Tensor] | None = None
        # the next episode of every scene, built ahead: building a scene simulates 3 s of traffic (60 frames), whose
        # cost is mostly per call, so stale entries are rebuilt together only when a resetting scene needs its own
        self._pool: State | None = None
        self._ready = torch.zeros(batch_size, dtype=torch.bool, device=dev)
        self.retry_failed = 0.0
        self._retry = torch.zeros(batch_size, dtype=torch.bool, device=dev)  # the next episode replays the last one
        self._tries = torch.zeros(batch_size, dtype=torch.int64, device=dev)  # replays of the scene being played
        self._set_seed(seed)

    # -- seeding -----------------------------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        check_construction(seed, self.device)
        seed = int(np.random.SeedSequence().generate_state(1)[0]) if seed is None else int(seed)
        scenes = torch.arange(self.batch_size[0], dtype=torch.int64, device=self.device)
        self._stream = _stream_key(scenes, _seed_key(seed))
        self._episodes = torch.zeros_like(self._episodes)
        self._ready = torch.zeros_like(self._ready)
        self._retry, self._tries = torch.zeros_like(self._retry), torch.zeros_like(self._tries)

    def seed_scenes(self, scenes: torch.Tensor, seeds: list[int | None]) -> None:
        """Give scene `scenes[j]` the stream of scene 0 of an env seeded `seeds[j]` (None: a fresh random seed) and
        restart its episode count: its episodes then depend on its own seed alone, not on its index (Gymnasium's
        per-sub-env seeds; with batch size 1 this is `set_seed(seeds[0])`)."""
        scenes = torch.as_tensor(scenes, dtype=torch.int64, device=self.device).reshape(-1)
        if scenes.numel() != len(seeds):
            raise ValueError(f"{len(seeds)} seeds for {scenes.numel()} scenes")
        keys = [_seed_key(int(np.random.SeedSequence().generate_state(1)[0]) if s is None else s) for s in seeds]
        keys_t = torch.tensor(keys, dtype=torch.int64, device=self.device)
        self._stream[scenes] = _stream_key(torch.zeros_like(scenes), keys_t)
        self._episodes[scenes] = 0
        self._ready[scenes] = False
        self._retry[scenes], self._tries[scenes] = False, 0

    def set_seeds(self, seeds: list[int]) -> None:
        """Split the scenes into len(seeds) equal groups, group k seeded as a whole env of that size with seeds[k]:
        scene b of group k then replays scene b of that env (the K members of one training process)."""
        bsz, k = self.batch_size[0], len(seeds)
        if k < 1 or bsz % k:
            raise ValueError(f"{bsz} scenes do not split into {k} equal groups: use a batch size that is a multiple")
        local = torch.arange(bsz // k, dtype=torch.int64, device=self.device)
        keys = torch.tensor([_seed_key(s) for s in seeds], dtype=torch.int64, device=self.device)
        self._stream = mix32(mix32(local + 0x51ED270B).repeat(k) ^ keys.repeat_interleave(bsz // k))
        self._episodes = torch.zeros_like(self._episodes)
        self._ready = torch.zeros_like(self._ready)
        self._retry, self._tries = torch.zeros_like(self._retry), torch.zeros_like(self._tries)

    @property
    def episodes_started(self) -> int:
        """Episodes begun since the last `set_seed`, over all scenes."""
        return int(self._episodes.sum())

    def scene_state(self, scenes: torch.Tensor) -> dict[str, Any]:
        """Everything the next steps of `scenes` depend on (their vehicles, the episodes built ahead, their seed
        streams and the last observation), as tensors: with `load_scene_state`, a stopped run goes on exactly."""
        if self._pool is None:
            raise RuntimeError("the env has not been reset yet: there is no scene state to save")
        scenes = torch.as_tensor(scenes, dtype=torch.int64, device=self.device)
        fields = dataclasses.fields(State)
        return {"sim": {f.name: getattr(self.sim.state, f.name)[scenes].clone() for f in fields},
                "pool": {f.name: getattr(self._pool, f.name)[scenes].clone() for f in fields},
                "ready": self._ready[scenes].clone(), "stream": self._stream[scenes].clone(),
                "episodes": self._episodes[scenes].clone(), "retry": self._retry[scenes].clone(),
                "tries": self._tries[scenes].clone(),
                "last": {k: v[scenes].clone() for k, v in self._last.items()}}

    def load_scene_state(self, scenes: torch.Tensor, state: dict[str, Any]) -> None:
        """Put back what `scene_state` saved into scenes `scenes` (after a reset, which builds the pool)."""
        if self._pool is None:
            raise RuntimeError("reset the env before loading a scene state into it")
        scenes = torch.as_tensor(scenes, dtype=torch.int64, device=self.device)
        dev = self.device
        self.sim.state.assign(scenes, State(**{k: v.to(dev) for k, v in state["sim"].items()}))
        self._pool.assign(scenes, State(**{k: v.to(dev) for k, v in state["pool"].items()}))
        self._ready[scenes] = state["ready"].to(dev)
        self._stream[scenes] = state["stream"].to(dev)
        self._episodes[scenes] = state["episodes"].to(dev)
        if "retry" in state:  # saved before retry_failed: no replay pending
            self._retry[scenes], self._tries[scenes] = state["retry"].to(dev), state["tries"].to(dev)
        for k, v in state["last"].items():
            self._last[k][scenes] = v.to(dev)

    def scene_keys(self, scenes: torch.Tensor) -> torch.Tensor:
        """The scene key of the next episode of each scene in `scenes` (the last one's again where it is replayed)."""
        position = self._episodes[scenes] - self._retry[scenes].long()
        return mix32(mix32(self._stream[scenes]) ^ mix32(position * 2 + 1))

    def _start_episodes(self, scenes: torch.Tensor) -> None:
        """Start the next episode of `scenes` from the pool, first rebuilding every stale entry if one of theirs is."""
        if bool((~self._ready[scenes]).any()):
            stale = (~self._ready).nonzero(as_tuple=True)[0]
            built = self.sim.new_scenes(self.scene_keys(stale))
            if self._pool is None:  # the first reset rebuilds every scene
                self._pool = built
            else:
                self._pool.assign(stale, built)
            self._ready[stale] = True
        self.sim.state.assign(scenes, self._pool.index(scenes))
        self._ready[scenes] = False
        retry = self._retry[scenes]
        self._episodes[scenes] += (~retry).long()
        self._tries[scenes] = torch.where(retry, self._tries[scenes] + 1, 0)
        self._retry[scenes] = False

    def _mark_retries(self, ended: torch.Tensor, success: torch.Tensor) -> None:
        """Decide, for the scenes whose episode just ended, whether their next episode replays it."""
        draw = mix32(mix32(self._stream ^ 0x3E7A1) ^ mix32(self._episodes * 2 + 1) ^ mix32(self._tries + 0x5D))
        again = ended & ~success & (draw.double() / 2**32 < self.retry_failed)
        self._retry = torch.where(ended, again, self._retry)
        self._ready[again] = False  # its entry in the pool is the stream's next scene: rebuilt as this one

    # -- EnvBase API -------------------------------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        bsz = self.batch_size[0]
        mask = None
        if tensordict is not None and "_reset" in tensordict:
            mask = tensordict.get("_reset").reshape(bsz).to(self.device)
        if mask is None or self._last is None:
            mask = torch.ones(bsz, dtype=torch.bool, device=self.device)
        scenes = mask.nonzero(as_tuple=True)[0]
        self._start_episodes(scenes)
        fresh = self.sim.observe(self.sim.state.index(scenes))
        # new tensors: the last step's are in its output tensordict ("next" of the finished scenes' last step), which
        # an in-place write would overwrite with the new scenes' values
        self._last = {k: v.clone() for k, v in (self._last or self.sim.observe()).items()}
        for k, v in fresh.items():
            self._last[k][scenes] = v
        false = torch.zeros(bsz, dtype=torch.bool, device=self.device)
        return self._output(self._last["observation"], self._last, done=false, terminated=false, truncated=false)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").reshape(-1)
        low, high = torch.stack(torch.aminmax(action)).tolist()  # one read of the device per step
        check_action(low if low < 0 else high, int(self.action_spec.space.n))
        out = self.sim.step(action)
        self._last = {k: out[k] for k in ("observation", "reward", *INFO_KEYS)}
        term, trunc = out["terminated"], out["truncated"]
        if self.retry_failed > 0:
            self._mark_retries(term | trunc, out["success"])
        return self._output(out["observation"], out, done=term | trunc, terminated=term, truncated=trunc,
                            reward=out["reward"])
