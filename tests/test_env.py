"""The intersection env: routes, the acceleration action, specs, seeding, extra keys, parallel env, bad input."""

from __future__ import annotations

import multiprocessing as mp
import signal
from concurrent.futures import ProcessPoolExecutor

import gymnasium as gym
import highway_env  # noqa: F401  (registers intersection-v0)
import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.envs.intersection import highway_config


def always(action: int):
    def policy(td):
        return td.set("action", torch.full(td.batch_size, action, dtype=torch.int64))
    return policy


def empty_road(env):
    """Reset, then remove every other vehicle (the always-present challenger included) and stop spawning."""
    td = env.reset()
    gym_env = env.base_env.gym_env
    gym_env.config["spawn_probability"] = 0.0
    gym_env.road.vehicles = [gym_env.vehicle]
    return td, gym_env


@pytest.mark.parametrize("task", list(TASKS))
def test_route_reaches_the_task_exit_on_an_empty_road(task):
    env = make_env(task, seed=3)
    td, gym_env = empty_road(env)
    for _ in range(15):
        td = env.step(always(2)(td))
        assert not td["next", "crashed"].item()
        assert gym_env.vehicle.on_road
        if td["next", "done"].item():
            break
        td = td["next"]
    assert td["next", "arrived"].item() and td["next", "success"].item() and td["next", "terminated"].item()
    assert gym_env.vehicle.lane_index[1] == TASKS[task]
    assert td["next", "reward"].item() == 1.0  # eq. 28: arrival replaces the speed term


@pytest.mark.parametrize("action,expected", [(0, -5.0), (1, 0.0), (2, 5.0)])
def test_accel_applies_the_commanded_acceleration_along_the_curve(action, expected):
    env = make_env("left", seed=1)
    td, gym_env = empty_road(env)
    gym_env.vehicle.speed = 5.0  # mid-range, so one second of +-5 m/s^2 stays inside [0, 10]
    gym_env.vehicle.commanded_acceleration = 0.0
    td = env.step(always(action)(td))
    assert td["next", "speed"].item() == pytest.approx(5.0 + expected, abs=1e-6)


def test_accel_speed_is_clipped_and_the_ego_turns():
    env = make_env("left", seed=1)
    td, gym_env = empty_road(env)
    speeds, headings = [], []
    for _ in range(6):
        td = env.step(always(2)(td))["next"]
        speeds.append(td["speed"].item())
        headings.append(gym_env.vehicle.heading)
        if td["done"].item():
            break
    assert max(speeds) == pytest.approx(10.0)  # the speed range's top, not 10 + 5k
    assert abs(np.unwrap(headings)[-1] - np.unwrap(headings)[0]) > np.pi / 3  # it turned through the left curve
    td = env.reset()
    gym_env.vehicle.speed = 2.0
    td = env.step(always(0)(td))
    assert td["next", "speed"].item() == pytest.approx(0.0)  # braking stops at 0, never reverses


@pytest.mark.parametrize("num_workers", [1, 2])
def test_specs_and_extra_keys(num_workers):
    env = make_env("straight", seed=0, num_workers=num_workers)
    try:
        check_env_specs(env, seed=0)
        td = env.rollout(12, break_when_any_done=False)
        nxt = td["next"]
        for key in ("crashed", "arrived", "success", "speed", "distance", "episode_reward", "step_count"):
            assert key in nxt.keys()
        assert nxt["observation"].shape[-2:] == (15, 5)
        assert td["action"].dtype == torch.int64
        assert bool((nxt["success"] == (nxt["arrived"] & ~nxt["crashed"])).all())
        assert bool((nxt["speed"] >= 0).all()) and bool((nxt["speed"] <= 10 + 1e-5).all())
        if num_workers == 2:
            assert td.batch_size[0] == 2
            assert not torch.equal(td[0]["observation"], td[1]["observation"])  # workers seeded differently
    finally:
        env.close()


def test_parallel_env_steps_each_worker_like_its_own_env():
    """Worker k of a parallel env replays exactly what a single env with worker k's stream seed would."""
    from trl_torchrl.envs import worker_seeds

    par = make_env("left", seed=3, num_workers=2)
    try:
        both = par.rollout(25, always(2), break_when_any_done=False)
    finally:
        par.close()
    for k, s in enumerate(worker_seeds(3, 2)):
        alone = make_env("left", seed=s).rollout(25, always(2), break_when_any_done=False)
        assert torch.equal(alone["next", "observation"], both[k]["next", "observation"])
        assert torch.equal(alone["next", "done"], both[k]["next", "done"])
        assert alone["next", "done"].any()  # the comparison crosses an episode boundary (a reset in the worker)


def test_prefetched_scenes_are_the_scenes_and_are_used():
    """A worker's background-built next scene is the one a plain reset would build, and the reset takes it."""
    from trl_torchrl.envs.intersection import IntersectionEnv

    plain = IntersectionEnv("left", seed=7)
    fetching = IntersectionEnv("left", seed=7, prefetch=True)
    try:
        a = plain.rollout(25, always(2), break_when_any_done=False)
        gym_envs = []
        fetching.set_seed(7)
        td = fetching.reset()
        for _ in range(25):
            td = fetching.step_and_maybe_reset(always(2)(td))[1]
            gym_envs.append(fetching.gym_env)
        fetching.set_seed(7)
        b = fetching.rollout(25, always(2), break_when_any_done=False)
    finally:
        plain.close()
        fetching.close()
    assert torch.equal(a["next", "observation"], b["next", "observation"])
    assert torch.equal(a["next", "reward"], b["next", "reward"])
    assert a["next", "done"].sum() >= 2  # the second episode onwards starts from a prefetched scene
    assert len({id(e) for e in gym_envs}) == 2  # the two highway-env instances swap at each reset


def test_distance_is_the_integrated_path_length():
    env = make_env("right", seed=5)
    td, _ = empty_road(env)
    td = env.step(always(1)(td))  # hold 10 m/s for one second
    assert td["next", "distance"].item() == pytest.approx(10.0, rel=1e-6)


def rollout_actions(env, n=20):
    gen = torch.Generator().manual_seed(0)
    actions = torch.randint(0, 3, (n,), generator=gen)
    it = iter(actions)
    return env.rollout(n, lambda td: td.set("action", next(it)), break_when_any_done=False)


def test_same_seed_same_rollout_different_seed_differs():
    a = rollout_actions(make_env("left", seed=7))
    b = rollout_actions(make_env("left", seed=7))
    c = rollout_actions(make_env("left", seed=8))
    assert (a == b).all()
    assert not torch.equal(a["next", "observation"], c["next", "observation"])
    env = make_env("left", seed=0)
    env.set_seed(7)
    assert (rollout_actions(env) == a).all()  # set_seed restarts the episode stream


def test_matches_highway_env_itself_under_always_faster():
    """With highway-env's own actions, the wrapper reproduces highway-env's intersection scene for scene."""
    config = highway_config("left", action="meta")
    raw = gym.make("intersection-v0", config=config).unwrapped
    ours = make_env("left", seed=11, action="meta")
    for _ in range(3):
        td = ours.reset()
        raw.reset(seed=ours.base_env._scene_seed)
        while True:
            td = ours.step(always(2)(td))
            obs, reward, terminated, truncated, info = raw.step(2)
            np.testing.assert_array_equal(td["next", "observation"].numpy(), obs)
            assert td["next", "reward"].item() == pytest.approx(reward)
            assert td["next", "crashed"].item() == info["crashed"]
            if terminated or truncated:
                assert td["next", "done"].item()
                break
            td = td["next"]


@pytest.mark.parametrize("task,low,high", [("left", 0.2, 0.8), ("straight", 0.2, 0.8), ("right", 0.0, 0.35)])
def test_always_accelerate_crash_rate_is_highway_envs(task, low, high):
    """About half the left/straight episodes and few right turns crash when the ego never yields (200 highway-env
    episodes per task: 0.44 / 0.44 / 0.12, `results/fidelity/fidelity.json`);
    20 fixed scenes per task, bounds wide enough for binomial noise (sd ~0.11)."""
    env = make_env(task, seed=100)
    crashes = 0
    for _ in range(20):
        td = env.rollout(20, always(2))
        crashes += int(td["next", "crashed"][-1].item())
    assert low <= crashes / 20 <= high


def test_bad_inputs_fail_at_once_with_the_valid_values():
    with pytest.raises(ValueError, match="valid tasks are left, straight, right"):
        make_env("uturn")
    with pytest.raises(ValueError, match="valid action spaces are accel, meta"):
        make_env("left", action="steer")
    with pytest.raises(ValueError, match="unknown highway-env config key.*spawn_probabilty.*valid keys"):
        make_env("left", spawn_probabilty=0.2)
    with pytest.raises(ValueError, match="num_workers"):
        make_env("left", num_workers=0)


def test_highway_failure_names_task_and_seed():
    env = make_env("right", seed=4, policy_frequency=0)  # 1 / policy_frequency fails inside highway-env's step
    td = env.reset()
    with pytest.raises(RuntimeError, match=r"task 'right', scene seed \d+ \(stream seed 4, episode 0\)"):
        env.step(always(1)(td))


def test_parallel_worker_failure_is_clear_and_leaves_no_worker():
    before = set(mp.active_children())  # under pytest-xdist, other tests' processes may still be closing
    env = make_env("left", seed=4, num_workers=2, policy_frequency=0)
    with pytest.raises(RuntimeError, match="a worker of the parallel 'left' env failed"):
        env.rollout(3)
    assert set(mp.active_children()) <= before


def test_relative_observation_is_the_absolute_one_minus_the_ego():
    from trl_torchrl.envs.highway import PAPER_CONFIG

    absolute = make_env("left", seed=2).reset()["observation"]
    relative = make_env("left", seed=2, observation={**PAPER_CONFIG["observation"], "absolute": False}).reset()
    rel, ego = relative["observation"], absolute[0]
    present = absolute[1:, 0] > 0
    torch.testing.assert_close(rel[0], ego)  # the ego row stays absolute
    torch.testing.assert_close(rel[1:][present, 1:], (absolute[1:][present, 1:] - ego[1:]).clamp(-1, 1))


def test_velocity_change_follows_each_vehicle_across_rows():
    from tensordict import TensorDict

    from trl_torchrl.envs.transforms import VelocityChange

    def row(x, y, vx, vy):  # metres and m/s -> the observation's normalised units (paper ranges)
        return [1.0, x / 100, y / 100, vx / 20, vy / 20]

    before = {"ego": (0, 0, 0, -10), "brakes": (20, 5, -8, 0), "turns": (-30, 2, 9, 0), "stands": (3, 40, 0, 0)}
    now_v = {"ego": (0, -5), "brakes": (-3, 0), "turns": (6, -6), "stands": (0, 0)}
    now = {k: (x + (vx + now_v[k][0]) / 2, y + (vy + now_v[k][1]) / 2, *now_v[k])
           for k, (x, y, vx, vy) in before.items()}
    prev_rows = [row(*before[k]) for k in ("ego", "brakes", "turns", "stands")] + [[0.0] * 5] * 2
    order = ("ego", "stands", "turns", "brakes")  # rows sorted anew: the vehicles swap rows
    now_rows = [row(*now[k]) for k in order] + [row(60, 60, 5, 0)] + [[0.0] * 5]  # one new vehicle, one absent row
    prev = torch.tensor(prev_rows)
    prev = torch.cat([prev, torch.full((6, 2), 9.0)], -1)  # the change seen before is not read again
    t = VelocityChange(step=(0.2, 0.2), radius=0.08)
    out = t._step(TensorDict({"observation": prev[None]}, [1]),
                  TensorDict({"observation": torch.tensor(now_rows)[None]}, [1]))
    dv = out["observation"][0, :, 5:] * 20
    expect = [[now_v[k][0] - before[k][2], now_v[k][1] - before[k][3]] for k in order] + [[0, 0], [0, 0]]
    torch.testing.assert_close(dv, torch.tensor(expect, dtype=torch.float32), atol=1e-4, rtol=0)
    torch.testing.assert_close(out["observation"][0, :, :5], torch.tensor(now_rows))


@pytest.mark.parametrize("backend", ["highway", "batched"])
def test_velocity_change_is_the_ego_s_own_and_zero_after_a_reset(backend):
    size = {"batch_size": 3} if backend == "batched" else {}
    env = make_env("left", seed=4, backend=backend, duration=4, time_feature=True, velocity_change=True, **size)
    td = env.rollout(9, always(2), break_when_any_done=False)
    check_env_specs(env)
    plain = make_env("left", seed=4, backend=backend, duration=4, time_feature=True, **size)
    base = plain.rollout(9, always(2), break_when_any_done=False)
    obs, nxt = td["observation"], td["next", "observation"]
    assert obs.shape[-2:] == (15, 8)
    torch.testing.assert_close(obs[..., :5], base["observation"][..., :5])  # the paper's features untouched
    torch.testing.assert_close(obs[..., 7], base["observation"][..., 5])  # the clock stays the last column
    torch.testing.assert_close(nxt[..., 0, 5:7], nxt[..., 0, 3:5] - obs[..., 0, 3:5])  # the ego's own change
    done = td["next", "done"].squeeze(-1)
    assert done.any() and (~done).any()
    time_axis = obs.ndim - 3
    after = obs.unbind(time_axis)[1:]
    for step, (was_done, seen) in enumerate(zip(done.unbind(time_axis)[:-1], after)):
        assert (seen[was_done][..., 5:7] == 0).all()  # a fresh scene has no change to show
        kept = nxt.unbind(time_axis)[step][~was_done]
        torch.testing.assert_close(seen[~was_done], kept)  # a partial reset leaves the running scenes alone


@pytest.mark.parametrize("backend", ["highway", "batched"])
def test_time_feature_is_the_fraction_of_the_episode_left(backend):
    def run(time_feature):
        env = make_env("left", seed=4, backend=backend, duration=4, time_feature=time_feature)
        check_env_specs(env)
        return env.rollout(6, always(0), break_when_any_done=False).reshape(-1)

    plain, timed = run(False), run(True)
    assert timed["observation"].shape[-2:] == (15, 6)
    torch.testing.assert_close(timed["observation"][..., :5], plain["observation"])  # the paper's features untouched
    steps = timed["step_count"].squeeze(-1).float()
    torch.testing.assert_close(timed["observation"][..., 0, 5], 1 - steps / 4)
    torch.testing.assert_close(timed["next", "observation"][..., 0, 5], 1 - timed["next", "step_count"][..., 0] / 4)
    assert (timed["observation"][..., 1:, 5] == 0).all()
    assert timed["next", "truncated"].any()  # the rollout crossed a time-out, where the clock reads 0


def _parallel_env_keeps_ctrl_c() -> bool:
    before = signal.getsignal(signal.SIGINT)
    env = make_env("left", seed=0, num_workers=2)
    env.reset()
    kept = signal.getsignal(signal.SIGINT) is before
    env.close()
    return kept


def test_parallel_env_leaves_its_parents_ctrl_c_alone():
    # ParallelEnv builds one env in its parent, for the specs: only its workers leave SIGINT to the parent. The
    # parent itself may be a pool's worker (a sweep job in joblib's): Ctrl-C must still stop it.
    assert _parallel_env_keeps_ctrl_c()
    with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
        assert pool.submit(_parallel_env_keeps_ctrl_c).result(timeout=120)
