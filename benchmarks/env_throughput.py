"""Env throughput: raw highway-env vs the TorchRL env with 1 and 2 workers, measured alternately in one run.

    python benchmarks/env_throughput.py [--task left] [--steps 300] [--rounds 3] [--batched 1,64,1024,4096]

Every variant runs the same config and uniformly random actions; the single-process variants also share the scenes
(episode k of stream `seed` is the scene `episode_seed(seed, k)`) and the action sequence. Rounds alternate the
variants so that drift in machine load hits them alike. Two workers are measured two ways: a `ParallelEnv` stepped
in lock step (`torchrl_2_lockstep`: every step waits for the slower worker), and TorchRL's `MultiAsyncCollector`
over two single-scene envs (`torchrl_2`: each worker steps on its own; the trainer's `env.collector=async`).
Last line: ratio_single=<torchrl 1 worker / raw> ratio_parallel=<torchrl_2 / raw>.
`--batched B1,B2,...` also measures the batched backend at those batch sizes (`--batched-steps` env steps of B
decisions each, auto-resets included) in the same rounds, and prints its decisions/s and ratio to raw highway-env;
`--batched-kernels numba,torch` measures each frame kernel (compiled per scene on CPU; tensor ops, the GPU path),
`--batched-threads 2` lets it use both cores of a 2-core machine.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import torch
from torchrl.collectors import MultiAsyncCollector

from trl_torchrl.apps import count_list, device, kernel_list, positive_int
from trl_torchrl.envs import TASKS, episode_seed, make_env, worker_env_fns
from trl_torchrl.envs.highway import TaskIntersectionEnv
from trl_torchrl.envs.intersection import highway_config
from trl_torchrl.errors import ArgumentParser


def action_sequence(steps: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 3, size=steps)


def raw_steps_per_s(task: str, steps: int, seed: int) -> float:
    env = TaskIntersectionEnv(config=highway_config(task))
    actions = action_sequence(steps, seed)
    episode = 0
    env.reset(seed=episode_seed(seed, episode))
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            episode += 1
            env.reset(seed=episode_seed(seed, episode))
    return steps / (time.perf_counter() - t0)


def torchrl_steps_per_s(env, steps: int, seed: int) -> float:
    """Decisions per second through `rollout` (auto-reset), as a collector drives the env."""
    n = max(1, env.batch_size.numel())
    decisions = max(1, steps // n)  # per env: the n envs step in lock step
    rows = decisions + 2  # whole rows of n actions: the rollout's, and what its resets draw
    actions = iter(torch.as_tensor(action_sequence(rows * n, seed)).view(rows, *env.batch_size))

    def policy(td):
        return td.set("action", next(actions))

    env.set_seed(seed)
    t0 = time.perf_counter()
    env.rollout(decisions, policy, break_when_any_done=False)
    return decisions * n / (time.perf_counter() - t0)


def collector_steps_per_s(batches, steps: int) -> float:
    """Frames per second drawn from a running collector's iterator (its workers started and reset already)."""
    t0, frames = time.perf_counter(), 0
    while frames < steps:
        frames += next(batches).numel()
    return frames / (time.perf_counter() - t0)


def batched_steps_per_s(env, steps: int, seed: int) -> float:
    """Decisions per second of a batched-backend env (B scenes per step), random actions, auto-resets included."""
    gen = torch.Generator().manual_seed(seed)

    def policy(td):
        return td.set("action", torch.randint(0, 3, td.batch_size, generator=gen))

    env.set_seed(seed)
    td = env.reset()  # the first full reset (B scenes built at once) is not part of the stepping rate
    t0 = time.perf_counter()
    env.rollout(steps, policy, break_when_any_done=False, auto_reset=False, tensordict=td)
    return steps * env.batch_size.numel() / (time.perf_counter() - t0)


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="left", choices=list(TASKS))
    parser.add_argument("--steps", type=positive_int, default=300, help="decisions per variant and round")
    parser.add_argument("--rounds", type=positive_int, default=3)
    parser.add_argument("--batched", type=count_list, default=[],
                        help="batch sizes of the batched backend, e.g. 1,64,1024,4096")
    parser.add_argument("--batched-steps", type=positive_int, default=20,
                        help="env steps per batch size and round (fewer than an episode's length understate the "
                             "resets)")
    parser.add_argument("--device", type=device, default="cpu", help="device of the batched backend")
    parser.add_argument("--batched-threads", type=positive_int, default=1,
                        help="threads while the batched backend steps (highway-env runs use one per process)")
    parser.add_argument("--batched-kernels", type=kernel_list, default=["auto"],
                        help="frame kernels of the batched backend: any of auto, numba, torch, comma-separated")
    args = parser.parse_args()
    torch.set_num_threads(1)
    sizes = args.batched
    kernels = args.batched_kernels
    batched = {}
    for k in kernels:
        for b in sizes:
            env = make_env(args.task, seed=0, backend="batched", batch_size=b, device=args.device, kernel=k)
            # named by the kernel it runs: "auto" is one of the others (and measured once when both are asked)
            if batched.setdefault((env.base_env.sim.kernel, b), env) is not env:
                env.close()
    for env in batched.values():  # compile (or load the compiled kernel) before timing
        env.rollout(2, break_when_any_done=False)

    single = make_env(args.task, seed=0)
    parallel = make_env(args.task, seed=0, num_workers=2)
    # no policy: the collector's RandomPolicy (uniform actions). One transition per batch, as the trainer draws them;
    # between rounds each worker holds at most one finished step, so the other variants run on an idle machine
    collector = MultiAsyncCollector(worker_env_fns(args.task, seed=0, num_workers=2), None, frames_per_batch=1,
                                    total_frames=-1)
    results: dict[str, list[float]] = {"raw": [], "torchrl_1": [], "torchrl_2_lockstep": [], "torchrl_2": []}
    try:  # the workers are stopped whatever happens: left running, they keep the process alive
        batches = iter(collector)
        next(batches)  # workers started, first scenes built
        for r in range(args.rounds):
            results["raw"].append(raw_steps_per_s(args.task, args.steps, seed=r))
            results["torchrl_1"].append(torchrl_steps_per_s(single, args.steps, seed=r))
            results["torchrl_2_lockstep"].append(torchrl_steps_per_s(parallel, args.steps, seed=r))
            results["torchrl_2"].append(collector_steps_per_s(batches, args.steps))
            torch.set_num_threads(args.batched_threads)
            for (k, b), env in batched.items():
                results.setdefault(f"batched_{k}_{b}", []).append(batched_steps_per_s(env, args.batched_steps, seed=r))
            torch.set_num_threads(1)
            print(f"round {r}: " + "  ".join(f"{k}={v[-1]:.1f}/s" for k, v in results.items()), flush=True)
    finally:
        parallel.close()
        collector.shutdown()
    med = {k: statistics.median(v) for k, v in results.items()}
    print("median steps/s: " + "  ".join(f"{k}={v:.1f}" for k, v in med.items()))
    for k, b in batched:
        rate = med[f"batched_{k}_{b}"]
        print(f"batched B={b} kernel={k}: {rate:.0f} decisions/s = "
              f"{rate / med['raw']:.1f}x raw highway-env ({args.device}, {args.batched_threads} thread(s))")
    print(f"lock-step ParallelEnv(2): ratio {med['torchrl_2_lockstep'] / med['raw']:.3f}")
    print(f"ratio_single={med['torchrl_1'] / med['raw']:.3f} ratio_parallel={med['torchrl_2'] / med['raw']:.3f}")


if __name__ == "__main__":
    main()
