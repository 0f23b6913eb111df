"""The batched simulator through Gymnasium's vector API vs through TorchRL, side by side in one run.

    python benchmarks/gym_vector.py [--num-envs 1024] [--steps 20] [--rounds 3] [--threads 2] [--kernel numba]

`gym_vector`: `gymnasium.make_vec("trl_torchrl/Intersection-v0", num_envs=N, vectorization_mode="vector_entry_point")`
stepped with numpy actions (NEXT_STEP autoreset). `torchrl_batched`: `make_env(task, backend="batched",
batch_size=N)` through `step_and_maybe_reset`, as TorchRL's collectors drive it (finished scenes reset in
the same call). Both step uniformly random actions from an already reset batch (the first full reset, N scenes
built at once, is not timed), on `--threads` threads: the numba kernel's in both, and the torch ops' in TorchRL's
(the vector env runs those on one thread: see `IntersectionVectorEnv`). Rounds alternate the two so that load from
other processes hits them alike. Last line: gym_vector_decisions_per_s=<median>
torchrl_batched_decisions_per_s=<median> num_envs=<N>.
"""

from __future__ import annotations

import statistics
import time

import gymnasium
import numpy as np
import torch

import trl_torchrl  # noqa: F401  (registers trl_torchrl/Intersection-v0)
from trl_torchrl.apps import positive_int
from trl_torchrl.envs import KERNELS, TASKS, make_env
from trl_torchrl.errors import ArgumentParser


def gym_rate(envs, steps: int, rng: np.random.Generator) -> float:
    t0 = time.perf_counter()
    for _ in range(steps):
        envs.step(rng.integers(0, 3, envs.num_envs))
    return steps * envs.num_envs / (time.perf_counter() - t0)


def torchrl_rate(env, td, steps: int, gen: torch.Generator):
    """Decisions/s stepping as TorchRL's collectors do (`step_and_maybe_reset`), and the tensordict to go on from."""
    t0 = time.perf_counter()
    for _ in range(steps):
        td.set("action", torch.randint(0, 3, td.batch_size, generator=gen))
        _, td = env.step_and_maybe_reset(td)
    return steps * env.batch_size.numel() / (time.perf_counter() - t0), td


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="left", choices=list(TASKS))
    parser.add_argument("--num-envs", type=positive_int, default=1024, help="sub-envs (scenes stepped at once)")
    parser.add_argument("--steps", type=positive_int, default=20, help="vector steps per variant and round")
    parser.add_argument("--rounds", type=positive_int, default=3)
    parser.add_argument("--threads", type=positive_int, default=torch.get_num_threads(),
                        help="threads of the frame kernel (and of TorchRL's torch ops)")
    parser.add_argument("--kernel", default="numba", choices=KERNELS, help="frame kernel")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    n = args.num_envs

    envs = gymnasium.make_vec("trl_torchrl/Intersection-v0", num_envs=n, vectorization_mode="vector_entry_point",
                              task=args.task, kernel=args.kernel)
    envs.reset(seed=0)
    env = make_env(args.task, seed=0, backend="batched", batch_size=n, kernel=args.kernel)
    td = env.reset()
    rng, gen = np.random.default_rng(0), torch.Generator().manual_seed(0)
    gym_rate(envs, 2, rng)  # warm-up: the kernel loaded, every sub-env past its first step
    _, td = torchrl_rate(env, td, 2, gen)
    results: dict[str, list[float]] = {"gym_vector": [], "torchrl_batched": []}
    for r in range(args.rounds):
        results["gym_vector"].append(gym_rate(envs, args.steps, rng))
        rate, td = torchrl_rate(env, td, args.steps, gen)
        results["torchrl_batched"].append(rate)
        print(f"round {r}: " + "  ".join(f"{k}={v[-1]:.0f}/s" for k, v in results.items()), flush=True)
    envs.close()
    med = {k: statistics.median(v) for k, v in results.items()}
    print(f"task={args.task} kernel={env.base_env.sim.kernel} threads={args.threads} steps={args.steps} "
          f"rounds={args.rounds}")
    print(f"gym_vector_decisions_per_s={med['gym_vector']:.0f} "
          f"torchrl_batched_decisions_per_s={med['torchrl_batched']:.0f} num_envs={n}")


if __name__ == "__main__":
    main()
