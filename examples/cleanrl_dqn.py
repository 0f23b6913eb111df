"""A plain DQN in the CleanRL style (one file, torch only), trained on the batched intersection simulator through
Gymnasium's vector API, then evaluated greedily in highway-env, the reference simulator.

    python examples/cleanrl_dqn.py --task left
    python examples/cleanrl_dqn.py --total-timesteps 256 --num-envs 8 --learning-starts 64 --eval-episodes 2  # seconds

(The first batched run on a machine also compiles the simulator's kernel: about a minute, then cached.)

Nothing here is TorchRL: `import trl_torchrl` only registers `trl_torchrl/Intersection-v0` with Gymnasium.
`gymnasium.make_vec(..., vectorization_mode="vector_entry_point")` is the batched simulator (numpy observations,
NEXT_STEP autoreset); `gymnasium.make(..., backend="highway")` is highway-env itself, with the same spaces.
"""

from __future__ import annotations

import argparse
import copy
import random
import time
from collections import deque

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import trl_torchrl  # noqa: F401  (registers trl_torchrl/Intersection-v0)

ENV_ID = "trl_torchrl/Intersection-v0"


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="left", choices=("left", "straight", "right"), help="the ego's destination")
    p.add_argument("--seed", type=int, default=1, help="seed of the sub-envs, the network and the exploration")
    p.add_argument("--num-envs", type=int, default=16, help="sub-envs of the vector env (scenes stepped at once)")
    p.add_argument("--total-timesteps", type=int, default=150_000, help="decisions to train on, over all sub-envs")
    p.add_argument("--learning-rate", type=float, default=5e-4, help="Adam learning rate")
    p.add_argument("--buffer-size", type=int, default=100_000, help="replay buffer capacity (transitions)")
    p.add_argument("--gamma", type=float, default=0.95, help="discount factor (episodes last 15 decisions at most)")
    p.add_argument("--batch-size", type=int, default=64, help="transitions per gradient step")
    p.add_argument("--updates-per-step", type=int, default=2, help="gradient steps per vector step")
    p.add_argument("--target-network-frequency", type=int, default=500, help="gradient steps between target copies")
    p.add_argument("--start-e", type=float, default=1.0, help="epsilon at the start")
    p.add_argument("--end-e", type=float, default=0.05, help="epsilon after the exploration fraction")
    p.add_argument("--exploration-fraction", type=float, default=0.3, help="fraction of training that anneals epsilon")
    p.add_argument("--learning-starts", type=int, default=2_000, help="decisions collected before the first update")
    p.add_argument("--hidden", type=int, default=256, help="units of each of the Q-network's two hidden layers")
    p.add_argument("--eval-episodes", type=int, default=100, help="greedy highway-env episodes after training")
    p.add_argument("--eval-seed", type=int, default=10_000, help="episode k of the evaluation is reset with seed+k")
    p.add_argument("--log-every", type=int, default=10_000, help="decisions between progress lines")
    p.add_argument("--threads", type=int, default=1, help="torch threads (the simulator's kernel uses as many)")
    args = p.parse_args()
    counts = ("num_envs", "total_timesteps", "buffer_size", "batch_size", "updates_per_step",
              "target_network_frequency", "hidden", "eval_episodes", "log_every", "threads")
    bad = [f"--{k.replace('_', '-')}" for k in counts if getattr(args, k) < 1]
    if bad:
        p.error(f"{', '.join(bad)} must be at least 1")
    if args.total_timesteps < args.num_envs:  # each iteration takes one decision in every sub-env
        p.error(f"--total-timesteps ({args.total_timesteps}) below --num-envs ({args.num_envs}) trains nothing: "
                "raise it, or lower --num-envs")
    if args.total_timesteps <= args.learning_starts:
        p.error(f"--total-timesteps ({args.total_timesteps}) at or below --learning-starts ({args.learning_starts}) "
                "trains nothing: raise it, or lower --learning-starts")
    return args


class QNetwork(nn.Module):
    def __init__(self, obs_shape: tuple[int, ...], n_actions: int, hidden: int) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Flatten(), nn.Linear(int(np.prod(obs_shape)), hidden), nn.ReLU(),
                                 nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, n_actions))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def linear_schedule(start_e: float, end_e: float, duration: int, t: int) -> float:
    return max(end_e, start_e + (end_e - start_e) * t / max(1, duration))


class ReplayBuffer:
    """Transitions (obs, action, reward, next obs, terminated) in preallocated numpy arrays, a ring."""

    def __init__(self, size: int, obs_shape: tuple[int, ...], rng: np.random.Generator) -> None:
        self.obs = np.zeros((size, *obs_shape), np.float32)
        self.next_obs = np.zeros((size, *obs_shape), np.float32)
        self.actions = np.zeros(size, np.int64)
        self.rewards = np.zeros(size, np.float32)
        self.terminated = np.zeros(size, np.float32)
        self.size, self.pos, self.full, self.rng = size, 0, False, rng

    def add(self, obs, next_obs, actions, rewards, terminated) -> None:
        for i in range(len(actions)):
            j = self.pos
            self.obs[j], self.next_obs[j], self.actions[j] = obs[i], next_obs[i], actions[i]
            self.rewards[j], self.terminated[j] = rewards[i], terminated[i]
            self.pos = (self.pos + 1) % self.size
            self.full = self.full or self.pos == 0

    def __len__(self) -> int:
        return self.size if self.full else self.pos

    def sample(self, batch_size: int) -> tuple[torch.Tensor, ...]:
        idx = self.rng.integers(0, len(self), batch_size)
        return tuple(torch.from_numpy(a[idx]) for a in
                     (self.obs, self.actions, self.rewards, self.next_obs, self.terminated))


def evaluate(q_network: QNetwork, task: str, episodes: int, seed: int) -> dict[str, float]:
    """Greedy episodes in highway-env (episode k reset with seed + k): success, crash and arrival rates."""
    env = gym.make(ENV_ID, task=task, backend="highway")
    outcomes = []
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k)
        done = False
        while not done:
            with torch.no_grad():
                action = int(q_network(torch.as_tensor(obs).unsqueeze(0)).argmax(1))
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        outcomes.append((info["success"], info["crashed"], info["arrived"]))
    env.close()
    success, crashed, arrived = np.mean(np.asarray(outcomes, dtype=float), axis=0) if outcomes else (0.0,) * 3
    return {"success": float(success), "crashed": float(crashed), "arrived": float(arrived)}


if __name__ == "__main__":
    args = parse_args()
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    # small networks and batches gain little from a second thread, and lose much when the cores are shared
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)

    # the batched simulator: args.num_envs scenes in one process, numpy in and out
    envs = gym.make_vec(ENV_ID, num_envs=args.num_envs, vectorization_mode="vector_entry_point", task=args.task)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs_shape, n_actions = envs.single_observation_space.shape, int(envs.single_action_space.n)

    q_network = QNetwork(obs_shape, n_actions, args.hidden)
    optimizer = torch.optim.Adam(q_network.parameters(), lr=args.learning_rate)
    target_network = copy.deepcopy(q_network)
    rb = ReplayBuffer(args.buffer_size, obs_shape, rng)

    obs, _ = envs.reset(seed=args.seed)
    # NEXT_STEP autoreset: the step after a sub-env's episode ends only resets it, so (obs, next_obs) there is no
    # transition and goes unrecorded
    autoreset = np.zeros(args.num_envs, dtype=bool)
    returns = np.zeros(args.num_envs)
    recent = deque(maxlen=200)  # (success, return) of the latest finished training episodes
    updates, next_log, start = 0, args.log_every, time.time()
    iterations = args.total_timesteps // args.num_envs
    for iteration in range(iterations):
        global_step = (iteration + 1) * args.num_envs
        epsilon = linear_schedule(args.start_e, args.end_e, int(args.exploration_fraction * iterations), iteration)
        with torch.no_grad():
            actions = q_network(torch.from_numpy(obs)).argmax(1).numpy()
        explore = rng.random(args.num_envs) < epsilon
        actions = np.where(explore, rng.integers(0, n_actions, args.num_envs), actions)

        next_obs, rewards, terminations, truncations, infos = envs.step(actions)

        real = ~autoreset
        rb.add(obs[real], next_obs[real], actions[real], rewards[real], terminations[real])
        returns = np.where(autoreset, 0.0, returns + rewards)
        dones = terminations | truncations
        for i in np.flatnonzero(dones):
            recent.append((bool(infos["success"][i]), returns[i]))
        autoreset, obs = dones, next_obs

        if global_step > args.learning_starts:
            for _ in range(args.updates_per_step):
                b_obs, b_actions, b_rewards, b_next_obs, b_terminated = rb.sample(args.batch_size)
                with torch.no_grad():
                    target_max = target_network(b_next_obs).max(1).values
                    td_target = b_rewards + args.gamma * target_max * (1 - b_terminated)
                old_val = q_network(b_obs).gather(1, b_actions.unsqueeze(1)).squeeze(1)
                loss = F.mse_loss(old_val, td_target)
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(q_network.parameters(), 10.0)
                optimizer.step()
                updates += 1
                if updates % args.target_network_frequency == 0:
                    target_network.load_state_dict(q_network.state_dict())

        if global_step >= next_log or iteration == iterations - 1:
            next_log += args.log_every
            succ = np.mean([s for s, _ in recent]) if recent else float("nan")
            ret = np.mean([r for _, r in recent]) if recent else float("nan")
            print(f"step={global_step} epsilon={epsilon:.3f} updates={updates} train_success={succ:.3f} "
                  f"train_return={ret:.2f} sps={global_step / (time.time() - start):.0f}", flush=True)
    envs.close()

    result = evaluate(q_network, args.task, args.eval_episodes, args.eval_seed)
    print(f"highway-env greedy evaluation, task={args.task}, {args.eval_episodes} episodes: "
          f"success={result['success']:.3f} crashed={result['crashed']:.3f} arrived={result['arrived']:.3f}")
