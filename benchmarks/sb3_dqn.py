"""Stable-Baselines3's DQN on the same intersection, as a baseline for benchmarks/learning.py.

    pip install 'trl-torchrl[bench]'
    python benchmarks/sb3_dqn.py --task left --seed 0 --frames 20000

SB3 trains on the batched backend (B scenes as an SB3 `VecEnv`, `algo.updates_per_step` gradient steps per
transition) with the trainer's DQN hyperparameters, composed from conf/ as `algo=dqn` (SB3 keeps its own loss,
Huber), and is evaluated greedily in highway-env on the trainer's evaluation scenes, as every agent of the
benchmark.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from _common import add_overwrite, compose_config, refuse_overwrite

from trl_torchrl.apps import non_negative_int, positive_int
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.envs.batched import BatchedIntersectionEnv
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.evaluation import EVAL_SEED, run_episodes, summarize

try:
    from stable_baselines3 import DQN
    from stable_baselines3.common.vec_env import VecEnv
except ImportError:  # pragma: no cover - an optional benchmark dependency
    fail("the SB3 baseline needs stable-baselines3: pip install 'trl-torchrl[bench]'")

class BatchedVecEnv(VecEnv):
    """The batched backend as an SB3 VecEnv: finished scenes reset at once, their last observation in the info."""

    def __init__(self, task: str, num_envs: int, seed: int) -> None:
        self.env = BatchedIntersectionEnv(task, batch_size=num_envs, seed=seed)
        obs_shape = tuple(self.env.observation_spec["observation"].shape[1:])
        super().__init__(num_envs, gym.spaces.Box(-1.0, 1.0, obs_shape, np.float32),
                         gym.spaces.Discrete(int(self.env.action_spec.space.n)))
        self._td = None
        self._actions = None

    def reset(self):
        self._td = self.env.reset()
        return self._td["observation"].numpy().copy()

    def step_async(self, actions) -> None:
        self._actions = torch.as_tensor(actions, dtype=torch.int64).view(-1)

    def step_wait(self):
        nxt = self.env.step(self._td.set("action", self._actions))["next"]
        obs = nxt["observation"].numpy().copy()
        reward = nxt["reward"].view(-1).numpy().copy()
        done, terminated = nxt["done"].view(-1).numpy().copy(), nxt["terminated"].view(-1).numpy()
        infos = [{} for _ in range(self.num_envs)]
        self._td = nxt
        if done.any():
            for i in np.flatnonzero(done):  # SB3 bootstraps through a time limit, not through a terminal state
                infos[i] = {"terminal_observation": obs[i].copy(), "TimeLimit.truncated": not bool(terminated[i])}
            self._td = self.env.reset(nxt.clone().set("_reset", nxt["done"]))
            obs = self._td["observation"].numpy().copy()
        return obs, reward, done, infos

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)] * self.num_envs

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        raise NotImplementedError(method_name)

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * self.num_envs


def train_and_evaluate(task: str, seed: int, frames: int, num_envs: int = 32, eval_episodes: int = 100) -> dict:
    torch.set_num_threads(1)
    a = compose_config("algo=dqn").algo  # the trainer's DQN hyperparameters
    venv = BatchedVecEnv(task, num_envs, seed)
    model = DQN("MlpPolicy", venv, learning_rate=a.lr, buffer_size=a.buffer_size, learning_starts=a.warmup_steps,
                batch_size=a.batch_size, gamma=a.gamma, train_freq=1, gradient_steps=num_envs * a.updates_per_step,
                target_update_interval=a.target_period, exploration_initial_eps=a.exploration.eps_init,
                exploration_final_eps=a.exploration.eps_end,
                exploration_fraction=min(1.0, a.exploration.steps / frames), max_grad_norm=a.grad_clip,
                policy_kwargs={"net_arch": list(a.num_cells)}, seed=seed, device="cpu")
    t0 = time.perf_counter()
    model.learn(total_timesteps=frames)
    wall = time.perf_counter() - t0
    env = make_env(task, seed=EVAL_SEED)

    def policy(td):
        action, _ = model.predict(td["observation"].numpy(), deterministic=True)
        return td.set("action", torch.as_tensor(action, dtype=torch.int64))

    metrics = summarize(run_episodes(env, policy, eval_episodes))
    env.close()
    venv.close()
    return {"task": task, "algo": "sb3_dqn", "seed": seed, "frames": int(model.num_timesteps), "wall_s": wall,
            **metrics}


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="left", choices=list(TASKS))
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--frames", type=positive_int, default=20000)
    parser.add_argument("--num-envs", type=positive_int, default=32)
    parser.add_argument("--eval-episodes", type=positive_int, default=100)
    parser.add_argument("--out", help="also write the result to this JSON file (written when finished)")
    add_overwrite(parser)
    args = parser.parse_args()
    refuse_overwrite([args.out] if args.out else [], args.overwrite)
    result = json.dumps(train_and_evaluate(args.task, args.seed, args.frames, args.num_envs, args.eval_episodes),
                        indent=2)
    if args.out:
        tmp = Path(args.out).with_suffix(".tmp")
        tmp.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(result)
        tmp.replace(args.out)
    print(result)


if __name__ == "__main__":
    main()
