"""The env contract: both backends declare the same specs and keys; the paper's settings are stated once."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from trl_torchrl.config import EnvConfig
from trl_torchrl.envs import BACKENDS, make_env
from trl_torchrl.envs.batched.sim import SimConfig
from trl_torchrl.envs.contract import DONE_KEYS, INFO_KEYS
from trl_torchrl.envs.intersection import highway_config
from trl_torchrl.envs.paper import PAPER_CONFIG, SCHEMA_KEYS, features_range

ROOT = Path(__file__).resolve().parents[1]


def _per_scene(env) -> dict:
    """(dtype, shape without the batch dims) of every leaf spec of `env`."""
    nb = len(env.batch_size)
    specs = (env.observation_spec, env.full_done_spec, env.full_reward_spec, env.full_action_spec)
    return {k: (spec[k].dtype, tuple(spec[k].shape[nb:])) for spec in specs for k in spec.keys(True, True)}


@pytest.mark.parametrize("action", ["accel", "meta"])
def test_backends_declare_the_same_specs_per_scene(action):
    one = make_env("left", seed=0, action=action).base_env
    many = make_env("left", seed=0, action=action, backend="batched", batch_size=3).base_env
    assert set(one.observation_spec.keys()) == {"observation", *INFO_KEYS}
    assert set(one.done_spec.keys()) == set(DONE_KEYS)
    assert _per_scene(one) == _per_scene(many)
    assert one.action_spec.space.n == many.action_spec.space.n
    one.close()


def test_backend_registry():
    assert tuple(BACKENDS) == ("highway", "batched")
    assert all(callable(b.env) and callable(b.gym) for b in BACKENDS.values())
    with pytest.raises(ValueError, match="unknown backend 'gpu': valid backends are highway, batched"):
        make_env("left", backend="gpu")


def test_paper_settings_are_stated_once():
    # the schema's env defaults and the simulator's come from envs/paper.py; the Hydra group does not restate them
    env = EnvConfig()
    assert {k: getattr(env, k) for k in SCHEMA_KEYS} == {k: PAPER_CONFIG[k] for k in SCHEMA_KEYS}
    assert not set(SCHEMA_KEYS) & set(yaml.safe_load((ROOT / "conf/env/paper.yaml").read_text()))
    sim, obs = SimConfig(), PAPER_CONFIG["observation"]
    assert (sim.duration, sim.simulation_frequency, sim.spawn_probability, sim.initial_vehicle_count) == \
        tuple(PAPER_CONFIG[k] for k in SCHEMA_KEYS)
    assert (sim.vehicles_count, sim.absolute, sim.features_range) == \
        (obs["vehicles_count"], obs["absolute"], features_range(obs["features_range"]))
    assert list(sim.accelerations) == PAPER_CONFIG["accelerations"]


def test_an_observation_override_changes_only_its_keys():
    from trl_torchrl.envs.batched.env import sim_config

    config = highway_config("left", observation={"see_behind": True})
    assert config["observation"] == {**PAPER_CONFIG["observation"], "see_behind": True}
    assert sim_config("left", "accel", observation={"see_behind": True}).see_behind
    assert not sim_config("left", "accel").see_behind
    with pytest.raises(ValueError, match="does not model observation.features"):
        sim_config("left", "accel", observation={"features": ["presence", "x", "y"]})


@pytest.mark.parametrize("backend", ["highway", "batched"])
def test_both_backends_refuse_the_same_bad_input_by_name(backend):
    import re

    import gymnasium
    import torch

    from trl_torchrl.envs.gym import ENV_ID

    size = {"batch_size": 2} if backend == "batched" else {}
    env = make_env("left", seed=0, backend=backend, **size)
    td = env.reset()
    for action in (-1, 3):  # torch and numpy would wrap -1 round to the last action
        td["action"] = torch.full(env.batch_size, action, dtype=torch.int64)
        with pytest.raises(ValueError, match=re.escape(f"action {action} is not one of the env's 3 actions: give an "
                                                       "index in [0, 3)")):
            env.step(td)
    with pytest.raises(ValueError, match="seed must be None or a whole number >= 0, got -2"):
        env.set_seed(-2)
    env.close()
    for kwargs, message in (({"seed": -1}, "seed must be None or a whole number >= 0, got -1"),
                            ({"seed": "a"}, "seed must be None or a whole number >= 0, got 'a'"),
                            ({"device": "meta"}, "device='meta': these envs run on 'cpu' or 'cuda[:index]'"),
                            ({"observation": {"vehicles_count": 0}}, "vehicles_count must be a whole number >= 1"),
                            ({"observation": {"vehicles_count": 2.5}}, "vehicles_count must be a whole number >= 1"),
                            ({"observation": {"type": "OccupancyGrid"}}, "observes highway-env's Kinematics rows")):
        with pytest.raises(ValueError, match=re.escape(message)):
            make_env("left", backend=backend, **size, **kwargs)
    if backend == "highway":
        with pytest.raises(ValueError, match="render_mode='rgb': highway-env renders 'human' or 'rgb_array'"):
            make_env("left", render_mode="rgb")
        g = gymnasium.make(ENV_ID)
        g.reset(seed=0)
        with pytest.raises(ValueError, match=re.escape("action -3 is not one of the env's 3 actions")):
            g.step(-3)
        g.close()
    else:
        with pytest.raises(ValueError, match=r"batch_size must be a whole number >= 1 \(the scenes stepped at once\)"):
            make_env("left", backend=backend, batch_size=2.5)
        with pytest.raises(ValueError, match="does not render: use make_env\\(..., backend='highway'"):
            make_env("left", backend=backend, render_mode="human")
        with pytest.raises(ValueError, match="threads= is the Gymnasium batched envs'"):
            make_env("left", backend=backend, threads=2)
        envs = gymnasium.make_vec(ENV_ID, num_envs=2)
        for seed in ("a", 1.5):  # a string counted as its letters, a float not iterable
            with pytest.raises(ValueError, match=r"reset\(seed=...\) takes an int or a list of 2 seeds"):
                envs.reset(seed=seed)
        with pytest.raises(ValueError, match="seed must be None or a whole number >= 0, got -1"):
            envs.reset(seed=[-1, 2])
        envs.close()
        with pytest.raises(NotImplementedError, match="does not render: use gymnasium.make"):
            gymnasium.make(ENV_ID, backend=backend).unwrapped.render()
    from trl_torchrl.envs import worker_env_fns

    with pytest.raises(ValueError, match="num_workers must be a whole number >= 1, got 0"):
        worker_env_fns("left", num_workers=0)
    with pytest.raises(ValueError, match="seed must be None or a whole number >= 0, got -1"):  # numpy's, before
        worker_env_fns("left", seed=-1, num_workers=2)
