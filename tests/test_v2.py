"""highway-env's intersection-v2 (other vehicles also find their front vehicle on connected lanes) in both backends:
the search lanes against highway-env's network, copied v2 scenes stepped by both, the two kernels frame by frame,
the Gymnasium id and the settings that choose it."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import torch

import trl_torchrl  # noqa: F401  (registers the ids)
from tests.test_batched import CheckedSimulator, highway, one_thread, sim_for, state_error  # noqa: F401 (fixture)
from tests.test_config import composed, rejected
from trl_torchrl.config import env_overrides_from, validate
from trl_torchrl.envs import make_env
from trl_torchrl.envs.batched import dynamics as dyn
from trl_torchrl.envs.batched import geometry as geo
from trl_torchrl.envs.batched.reference import lane_ids, state_from_highway
from trl_torchrl.envs.batched.sim import SimConfig

V2_ID = "trl_torchrl/Intersection-v2"


def test_search_lanes_are_highway_envs_connected_lanes():
    """Every lane's search lanes and offsets, as `Road.neighbour_vehicles` builds them from the network's graph."""
    net = highway(version="v2").road.network
    ids = lane_ids(net)
    id_of = {id(net.get_lane(index)): k for index, k in ids.items()}
    search = geo.search_lanes(geo.build_lanes(dtype=torch.float64), connected=True)
    for (start, end, _), k in ids.items():
        assert geo.lane_nodes(k) == (start, end)
        lane = net.get_lane((start, end, 0))
        want = [(k, 0.0)] + [(id_of[id(nxt[0])], lane.length) for nxt in net.graph.get(end, {}).values()]
        want += [(id_of[id(to[start][0])], -to[start][0].length) for to in net.graph.values() if start in to]
        ours = [(int(j), float(o)) for j, o, v in zip(search.ids[k], search.offset[k], search.valid[k]) if v]
        assert [j for j, _ in ours] == [j for j, _ in want]
        np.testing.assert_allclose([o for _, o in ours], [o for _, o in want], atol=1e-12)
    v0 = geo.search_lanes(geo.build_lanes(dtype=torch.float64), connected=False)
    assert v0.ids.squeeze(1).tolist() == list(range(geo.N_LANES))  # v0: the lane alone


@pytest.mark.parametrize("task,kernel", [("left", "numba"), ("straight", "torch")])
def test_each_decision_matches_highway_v2_from_copied_scenes(task, kernel):
    """Copy v2 highway-env scenes in at every decision, step both with the same actions, compare every vehicle, the
    observation, reward and flags. The v0 simulator, stepped from the same copies, departs from them: the scenes
    exercise the connected-lane search."""
    envs = [highway(task, version="v2", spawn_probability=0.0) for _ in range(3)]
    for seed, env in enumerate(envs):
        env.reset(seed=seed)
    actions = np.random.default_rng(0).integers(0, 3, size=(15, len(envs)))
    sims = {v: sim_for(task, batch=len(envs), kernel=kernel, spawn_probability=0.0, version=v) for v in ("v0", "v2")}
    worst, worst_v0, steps, running = 0.0, 0.0, 0, list(range(len(envs)))
    for t in range(15):
        copies = [state_from_highway(envs[k]) for k in running]
        outs = {}
        for v, sim in sims.items():
            sim.state = dyn.State.cat([c[0].clone() for c in copies])
            sim.batch_size = len(running)
            outs[v] = sim.step(torch.as_tensor(actions[t, running]))
        out = outs["v2"]
        for b, k in enumerate(running):
            obs, reward, terminated, truncated, info = envs[k].step(int(actions[t, k]))
            worst = max(worst, state_error(sims["v2"].state, b, copies[b][1], envs[k].road.vehicles))
            worst_v0 = max(worst_v0, state_error(sims["v0"].state, b, copies[b][1], envs[k].road.vehicles))
            np.testing.assert_allclose(out["observation"][b].numpy(), obs, atol=1e-6)
            assert float(out["reward"][b]) == pytest.approx(reward, abs=1e-6)
            assert bool(out["crashed"][b]) == info["crashed"] and bool(out["arrived"][b]) == info["arrived"]
            assert bool(out["terminated"][b]) == terminated and bool(out["truncated"][b]) == truncated
            steps += 1
        running = [k for b, k in enumerate(running) if not (out["terminated"][b] or out["truncated"][b])]
        if not running:
            break
    assert worst < 1e-6, worst
    assert worst_v0 > 0.1, worst_v0
    assert steps >= 15


def test_v2_compiled_frames_match_the_torch_frames():
    """The numba kernel against the torch path, frame by frame, through new v2 scenes' warm-up and 6 decisions of
    16 scenes with spawns and removals (float64)."""
    sim = CheckedSimulator(SimConfig(task="left", version="v2"), 16)
    sim.state = sim.new_scenes(torch.arange(16) + 7)
    gen = torch.Generator().manual_seed(0)
    for _ in range(6):
        sim.step(torch.randint(0, 3, (16,), generator=gen))
    assert sim.checked["frames"] == 6 * 20 and sim.checked["warm-up frames"] == 60
    assert sim.checked["crashed"] > 0 and sim.checked["lane"] > 0, sim.checked


@pytest.mark.parametrize("backend", ["highway", "batched"])
def test_gymnasium_v2_id(backend):
    env = gymnasium.make(V2_ID, task="left", backend=backend)
    obs, info = env.reset(seed=3)
    assert obs.shape == (15, 5) and env.observation_space.contains(obs)
    if backend == "highway":
        assert env.unwrapped.road.neighbour_vehicles_connected_lanes
    else:
        assert env.unwrapped._vec.env.cfg.version == "v2"
    obs, reward, terminated, truncated, info = env.step(2)
    assert env.observation_space.contains(obs) and {"crashed", "arrived", "success"} <= set(info)
    env.close()
    with pytest.raises(ValueError, match="make trl_torchrl/Intersection-v0 for another version"):
        gymnasium.make(V2_ID, task="left", version="v0")


def test_gymnasium_make_vec_v2_is_the_batched_v2_simulator():
    envs = gymnasium.make_vec(V2_ID, num_envs=4, vectorization_mode="vector_entry_point", task="left")
    assert envs.env.cfg.version == "v2"
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (4, 15, 5)
    envs.close()
    v0 = gymnasium.make_vec("trl_torchrl/Intersection-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert v0.env.cfg.version == "v0"
    v0.close()


def test_make_env_version_in_both_backends_and_bad_versions_fail_by_name():
    assert make_env("left", version="v2").base_env.gym_env.config["neighbour_vehicles_connected_lanes"]
    assert not make_env("left").base_env.gym_env.config["neighbour_vehicles_connected_lanes"]  # v0: the default
    batched = make_env("left", version="v2", backend="batched", batch_size=2, kernel="torch").base_env
    assert batched.cfg.version == "v2" and batched.sim.search is not None
    with pytest.raises(ValueError, match="valid versions are v0, v2"):
        make_env("left", version="v1", backend="batched")
    with pytest.raises(ValueError, match="pass version='v2'"):
        make_env("left", neighbour_vehicles_connected_lanes=True)


def test_config_env_version():
    cfg = composed("env.version=v2")
    validate(cfg)
    assert cfg.env.version == "v2" and composed().env.version == "v0"
    assert "env.version" in rejected("env.version=v1")
    assert env_overrides_from({**composed().env, "version": "v2", "extra": {}})["version"] == "v2"
