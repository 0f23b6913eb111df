"""The Gymnasium face of the project: `trl_torchrl/Intersection-v0` (make: highway-env or one batched scene;
make_vec: the batched simulator as a native VectorEnv) and the CleanRL-style example."""

from __future__ import annotations

import re
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
import torch
from conftest import REPO
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv

import trl_torchrl  # noqa: F401  (registers the ids)

ENV_ID = "trl_torchrl/Intersection-v0"
INFO_KEYS = ("crashed", "arrived", "success", "speed", "distance")


def vec(num_envs: int, **kw) -> VectorEnv:
    return gymnasium.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", task="left", **kw)


def run(envs: VectorEnv, actions: np.ndarray) -> list[tuple]:
    """The outputs of stepping `envs` with actions[t] at step t (copies)."""
    out = []
    for a in actions:
        obs, rew, term, trunc, info = envs.step(a)
        out.append((obs.copy(), rew.copy(), term.copy(), trunc.copy(), {k: info[k].copy() for k in INFO_KEYS}))
    return out


def test_ids_are_registered_by_importing_the_package_which_stays_light():
    assert ENV_ID in gymnasium.registry
    code = "import sys, trl_torchrl, gymnasium; assert 'trl_torchrl/Intersection-v0' in gymnasium.registry; " \
           "print(sorted(m for m in ('torch', 'torchrl', 'highway_env', 'numba') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("backend", ["highway", "batched"])
def test_check_env(backend, monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # the render check opens highway-env's "human" mode too
    env = gymnasium.make(ENV_ID, task="left", backend=backend)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not [str(w.message) for w in caught if "WARN:" in str(w.message)]
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (15, 5) and env.observation_space.contains(obs)
    done = False
    while not done:  # a whole episode stays in the declared space and reports the same info keys
        obs, reward, terminated, truncated, info = env.step(2)
        assert env.observation_space.contains(obs) and isinstance(reward, float)
        done = terminated or truncated
    assert set(INFO_KEYS) <= set(info)
    assert info["success"] == (info["arrived"] and not info["crashed"])
    assert terminated == (info["crashed"] or info["arrived"])
    env.close()


def test_make_vec_is_the_batched_simulator_as_a_native_vector_env():
    envs = vec(1024)
    assert isinstance(envs, VectorEnv) and not isinstance(envs, SyncVectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.single_observation_space.shape == (15, 5) and envs.single_action_space.n == 3
    assert envs.action_space.shape == (1024,)
    obs, infos = envs.reset(seed=0)
    assert isinstance(obs, np.ndarray) and obs.dtype == np.float32 and obs.shape == (1024, 15, 5)
    assert envs.observation_space.contains(obs)
    obs, rew, term, trunc, infos = envs.step(envs.action_space.sample())
    assert rew.shape == term.shape == trunc.shape == (1024,) and rew.dtype == np.float64 and term.dtype == bool
    for k in INFO_KEYS:
        assert infos[k].shape == (1024,) and infos[f"_{k}"].all()
    assert infos["crashed"].dtype == infos["arrived"].dtype == infos["success"].dtype == bool
    np.testing.assert_array_equal(infos["success"], infos["arrived"] & ~infos["crashed"])
    np.testing.assert_array_equal(term, infos["crashed"] | infos["arrived"])
    envs.close()
    # the single env's kind of the same spaces, so a policy fits both
    assert gymnasium.make(ENV_ID, task="left").observation_space == envs.single_observation_space


def test_autoreset_is_next_step_and_sub_envs_replay_the_single_env():
    """Sub-env i of reset(seed=s) plays the episodes of the one-scene env reset with seed s + i; the step after an
    episode ends returns the next episode's first observation, reward 0, no done flag, and ignores its action."""
    n, steps, seed = 4, 40, 7
    actions = np.random.default_rng(0).integers(0, 3, (steps, n))
    envs = vec(n)
    first, _ = envs.reset(seed=seed)
    out = run(envs, actions)
    dones = np.array([o[2] | o[3] for o in out])
    assert dones[:-1].any(axis=0).all(), "every sub-env should finish an episode within the steps"
    for i in range(n):
        single = gymnasium.make(ENV_ID, task="left", backend="batched")
        obs, _ = single.reset(seed=seed + i)
        np.testing.assert_array_equal(first[i], obs)
        ended = False
        for t in range(steps):
            o_obs, o_rew, o_term, o_trunc = (x[i] for x in out[t][:4])
            o_info = {k: v[i].item() for k, v in out[t][4].items()}
            if ended:  # the reset step: the next episode's first observation, as single.reset() gives
                obs, _ = single.reset()
                np.testing.assert_array_equal(o_obs, obs)
                assert o_rew == 0.0 and not o_term and not o_trunc
                ended = False
                continue
            obs, rew, term, trunc, info = single.step(int(actions[t, i]))
            np.testing.assert_array_equal(o_obs, obs)
            assert (o_rew, o_term, o_trunc) == (rew, term, trunc)
            assert o_info == info
            ended = term or trunc

    # the action at a reset step is ignored: other actions there give the same outputs, then and afterwards
    other = actions.copy()
    resets = np.zeros_like(dones)
    resets[1:] = dones[:-1]
    other[resets] = (other[resets] + 1) % 3
    envs.reset(seed=seed)
    for a, b in zip(out, run(envs, other)):
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)
    envs.close()


def test_per_sub_env_seeds_are_reproducible_and_independent_of_num_envs():
    steps = 25
    actions = np.random.default_rng(1).integers(0, 3, (steps, 8))
    a, b = vec(3), vec(3)
    obs_a, _ = a.reset(seed=11)
    obs_b, _ = b.reset(seed=[11, 12, 13])  # an int seed s is the list s, s + 1, ...
    np.testing.assert_array_equal(obs_a, obs_b)
    ra, rb = run(a, actions[:, :3]), run(b, actions[:, :3])
    for x, y in zip(ra, rb):
        np.testing.assert_array_equal(x[0], y[0])
    assert not np.array_equal(obs_a[0], obs_a[1])  # different seeds, different scenes

    # the sub-env seeded 13 plays the same stream at index 2 of 3 and index 5 of 8, whatever its neighbours do
    c = vec(8)
    obs_c, _ = c.reset(seed=[None, 3, 4, 5, 6, 13, 7, 8])
    np.testing.assert_array_equal(obs_c[5], obs_a[2])
    act_c = actions.copy()
    act_c[:, 5] = actions[:, 2]
    rc = run(c, act_c)
    for x, y in zip(ra, rc):
        np.testing.assert_array_equal(x[0][2], y[0][5])
        assert (x[1][2], x[2][2], x[3][2]) == (y[1][5], y[2][5], y[3][5])

    # reset() without a seed goes on along each sub-env's stream; reseeding replays it
    a.reset(seed=11)
    second, _ = a.reset()
    b.reset(seed=11)
    np.testing.assert_array_equal(b.reset()[0], second)
    assert not np.array_equal(second, obs_a)
    with pytest.raises(ValueError, match="3 seeds"):
        a.reset(seed=[1, 2])
    for e in (a, b, c):
        e.close()


def test_kernel_threads_change_neither_outputs_nor_the_callers_torch_threads():
    import torch

    outer = torch.get_num_threads()
    actions = np.random.default_rng(2).integers(0, 3, (12, 6))
    outs = []
    for threads in (1, 2):
        envs = vec(6, threads=threads)
        first, _ = envs.reset(seed=5)
        outs.append([first] + [o[0] for o in run(envs, actions)])
        assert torch.get_num_threads() == outer
        envs.close()
    for x, y in zip(*outs):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="threads must be >= 1"):
        vec(2, threads=0)


def test_reset_mask_resets_only_the_masked_sub_envs():
    envs = vec(4)
    envs.reset(seed=0)
    obs, *_ = envs.step(np.zeros(4, dtype=np.int64))
    mask = np.array([True, False, True, False])
    fresh, _ = envs.reset(seed=[20, None, 22, None], options={"reset_mask": mask})
    np.testing.assert_array_equal(fresh[~mask], obs[~mask])
    np.testing.assert_array_equal(fresh[mask], vec(4).reset(seed=[20, 0, 22, 0])[0][mask])
    envs.close()


def test_backends_and_vectorization_modes():
    with pytest.raises(ValueError, match="vectorization_mode='sync'"):
        vec(2, backend="highway")
    with pytest.raises(ValueError, match="does not render"):
        vec(2, render_mode="rgb_array")
    with pytest.raises(ValueError, match="unknown backend"):
        gymnasium.make(ENV_ID, backend="gpu")
    with pytest.raises(ValueError, match="kernel= is for backend='batched'"):
        gymnasium.make(ENV_ID, kernel="numba")
    with pytest.raises(ValueError, match="does not model policy_frequency"):
        vec(2, policy_frequency=2)
    for bad in (0, 2.5):  # named as the caller named it, not as the simulator's batch_size
        with pytest.raises(ValueError, match=f"num_envs must be a whole number >= 1, got {bad}"):
            vec(bad)
    assert vec(np.int64(2)).num_envs == 2
    # sync mode vectorises make(): highway-env sub-envs, with the same single spaces
    sync = gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", task="right", duration=3)
    assert isinstance(sync, SyncVectorEnv)
    assert sync.single_observation_space == vec(2).single_observation_space
    obs, _ = sync.reset(seed=0)
    _, _, _, _, infos = sync.step(np.array([2, 2]))
    assert obs.shape == (2, 15, 5) and "success" in infos
    sync.close()


def test_bad_steps_and_settings_are_one_line_errors():
    envs = vec(2)
    with pytest.raises(gymnasium.error.ResetNeeded, match="call reset"):  # the scenes are not built before reset
        envs.step(np.ones(2, dtype=int))
    envs.reset(seed=0, options={"reset_mask": np.array([True, False])})
    with pytest.raises(gymnasium.error.ResetNeeded, match="call reset"):  # nor is the one left out of the mask
        envs.step(np.ones(2, dtype=int))
    envs.reset(seed=0)
    for bad in (np.ones(3, dtype=int), [[0], [1]], np.array([0.5, 1.0])):
        with pytest.raises(ValueError, match=r"step\(\) takes 2 integer actions in \[0, 3\), one per sub-env"):
            envs.step(bad)
    for bad, action in ((np.array([0, 3]), 3), (np.array([-1, 0]), -1)):  # the env's own range check
        with pytest.raises(ValueError, match=re.escape(f"action {action} is not one of the env's 3 actions: give an "
                                                       "index in [0, 3)")):
            envs.step(bad)
    envs.step([1, 2])  # a list of ints is an action array
    envs.close()
    one = gymnasium.make(ENV_ID, backend="batched").unwrapped  # unwrapped: past Gymnasium's own order checker
    with pytest.raises(gymnasium.error.ResetNeeded, match="call reset"):
        one.step(1)
    one.reset(seed=0)
    for bad in (1.7, True, [1, 2]):
        with pytest.raises(ValueError, match=r"step\(\) takes an integer action in \[0, 3\)"):
            one.step(bad)
    for bad in (-1, 5):  # torch would wrap -1 round to action 2
        with pytest.raises(ValueError, match=re.escape(f"action {bad} is not one of the env's 3 actions")):
            one.step(bad)
    one.step(np.int32(2))
    one.close()
    for backend in ("highway", "batched"):  # bad values fail at make, by name, not in highway-env's first step
        for key, value, message in (("duration", "abc", "duration must be a number > 0, finite, got 'abc'"),
                                    ("duration", -1, "duration must be a number > 0, finite, got -1"),
                                    ("duration", float("inf"), "duration must be a number > 0, finite, got inf"),
                                    ("simulation_frequency", 2.5, "must be a whole number >= 1, got 2.5"),
                                    ("spawn_probability", float("nan"), "must be a number in [0, 1], got nan")):
            with pytest.raises(ValueError, match=re.escape(message)):
                gymnasium.make(ENV_ID, backend=backend, **{key: value})
    if not torch.cuda.is_available():  # a bare AssertionError from torch, before
        with pytest.raises(ValueError, match="device='cuda', but this torch sees no CUDA GPU: pass device='cpu'"):
            gymnasium.make(ENV_ID, backend="batched", device="cuda")


def test_cleanrl_example_runs_at_a_tiny_budget():
    out = subprocess.run(
        [sys.executable, "examples/cleanrl_dqn.py", "--total-timesteps", "128", "--num-envs", "8",
         "--learning-starts", "32", "--eval-episodes", "2", "--log-every", "64"],
        capture_output=True, text=True, cwd=REPO, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "updates=" in out.stdout and "train_success=" in out.stdout
    last = out.stdout.strip().splitlines()[-1]
    assert last.startswith("highway-env greedy evaluation, task=left, 2 episodes: success=")


@pytest.mark.parametrize("argv,message", [
    (["--num-envs", "0"], "--num-envs must be at least 1"),
    (["--total-timesteps", "4", "--num-envs", "8"], "--total-timesteps (4) below --num-envs (8) trains nothing"),
    (["--total-timesteps", "64", "--learning-starts", "64"], "at or below --learning-starts (64) trains nothing"),
])
def test_cleanrl_example_refuses_counts_that_train_nothing(argv, message):
    out = subprocess.run([sys.executable, "examples/cleanrl_dqn.py", *argv], capture_output=True, text=True,
                         cwd=REPO, timeout=120)
    assert out.returncode == 2 and message in out.stderr, out.stderr[-2000:]


def test_the_clock_is_make_envs_for_one_scene_and_each_sub_env():
    from trl_torchrl.envs import make_env

    actions = np.random.default_rng(1).integers(0, 3, 40)
    one = gymnasium.make(ENV_ID, task="left", backend="batched", time_feature=True)
    assert one.observation_space.shape == (15, 6)
    torchrl_env = make_env("left", backend="batched", seed=5, time_feature=True)  # scene 0: reset(seed=5)'s
    obs, _ = one.reset(seed=5)
    td = torchrl_env.reset()
    for a in actions:  # one episode, as the TorchRL env's clock (TimeLeft) reads it
        np.testing.assert_array_equal(obs, td["observation"][0].numpy())
        td["action"] = torch.tensor([int(a)])
        td = torchrl_env.step(td)["next"]
        obs, _, terminated, truncated, _ = one.step(int(a))
        if terminated or truncated:
            np.testing.assert_array_equal(obs, td["observation"][0].numpy())
            break
    assert terminated or truncated
    # each sub-env's clock is the one-scene env's, through its autoreset (whose reset step starts it again)
    n, steps = 3, 40
    clocked = vec(n, time_feature=True)
    assert clocked.single_observation_space.shape == (15, 6) and clocked.observation_space.shape == (n, 15, 6)
    actions = np.random.default_rng(2).integers(0, 3, (steps, n))
    first, _ = clocked.reset(seed=0)
    out = [clocked.step(a)[:4] for a in actions]
    for i in range(n):
        single = gymnasium.make(ENV_ID, task="left", backend="batched", time_feature=True)
        np.testing.assert_array_equal(first[i], single.reset(seed=i)[0])
        ended, resets = False, 0
        for t in range(steps):
            obs = out[t][0][i]
            if ended:
                np.testing.assert_array_equal(obs, single.reset()[0])
                ended, resets = False, resets + 1
                continue
            o, _, term, trunc, _ = single.step(int(actions[t, i]))
            np.testing.assert_array_equal(obs, o)
            ended = term or trunc
        assert resets >= 1
    with pytest.raises(ValueError, match=r"velocity_change is a TorchRL transform \(trl_torchrl.envs.make_env"):
        gymnasium.make(ENV_ID, velocity_change=True)
    raw = gymnasium.make(ENV_ID, observation={"clip": False, "normalize": False}, time_feature=True)
    obs, _ = raw.reset(seed=0)  # the clock's space is the env's own with [0, 1] for the clock
    assert raw.observation_space.contains(obs) and np.isinf(raw.observation_space.high[0, :5]).all()
    for kwargs, message in (({"duration": 0.1}, "needs episodes of at least one decision"),
                            ({"time_feature": "no"}, "time_feature must be True or False, got 'no'")):
        with pytest.raises(ValueError, match=re.escape(message)):
            gymnasium.make(ENV_ID, **{"time_feature": True, **kwargs})
