"""Learner speed: updates/s of the TorchRL single-run path against the stacked learner, side by side in one run.

    python benchmarks/learner.py [--members 10] [--updates 200] [--rounds 3] [--threads 1] [--device cpu]
        [--curve 1,10,100]

Rounds interleave the arms; the rates are medians over rounds. The single-run path is the trainer's on highway-env
(TorchRL `ReplayBuffer.sample` -> `DQNLoss` -> backward -> clip -> Adam -> `HardUpdate`; runs on the batched backend,
one seed included, train on the stacked learner); the stacked learner is `trl_torchrl.learn` as the trainer drives
it (`StackedDQN.store` of one env step's transitions, then `learn`: `StackedReplay.sample` -> one vmapped update of
K members, the replay's cached target values refreshed after each copy), eager and compiled. All on the default
recipe's network and batch size, with transitions collected on the batched backend. Compile time is excluded from
the rates and printed apart. Last line:
`updates_per_s_eager=... updates_per_s_compiled=... seed_updates_per_s_k<K>=... speedup_k<K>=...` (K: --members),
where `speedup_k<K>` is seed-updates/s of the K-member compiled learner over the single-run path.
"""

from __future__ import annotations

import statistics
import time
import warnings

import torch
from _common import compose_config

from trl_torchrl.apps import count_list, positive_int
from trl_torchrl.apps import device as device_arg
from trl_torchrl.errors import ArgumentParser
from trl_torchrl.learn.members import build_stacked_learner
from trl_torchrl.learn.replay import StackedReplay
from trl_torchrl.learn.update import dqn_update
from trl_torchrl.builders import build_buffer, build_env, build_loss, build_policy
from trl_torchrl.envs import TASKS

warnings.filterwarnings("ignore")


def transitions(cfg, frames: int):
    env = build_env(cfg, 0, 64, "batched")
    td = env.rollout(frames // 64, break_when_any_done=False).reshape(-1)
    env.close()
    return td


def single_path(cfg, data, device):
    """Today's single-run update, as a function doing n updates."""
    env = build_env(cfg, 0, 1, "batched")
    qnet, greedy, exploration, policy = build_policy(cfg, env, None, None, device)
    loss, updater = build_loss(cfg, greedy, env)
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.algo.lr)
    buffer = build_buffer(cfg, device)
    buffer.extend(data.select("observation", "action", ("next", "observation"), ("next", "reward"),
                              ("next", "done"), ("next", "terminated")).to(device))

    def run(n: int) -> None:
        for _ in range(n):
            dqn_update(buffer, loss, optim, updater, cfg.algo.grad_clip)[0].item()

    return run, None


def stacked(cfg, data, device, members: int, compile: bool):
    """The stacked learner of `members` seeds, as a function doing n updates (compiled on the first call here)."""
    env = build_env(cfg, 0, 1, "batched")
    learner = build_stacked_learner(cfg, env, list(range(members)), device, compile=compile)
    gens = [torch.Generator().manual_seed(s) for s in range(members)]
    replay = StackedReplay(members, cfg.algo.buffer_size, cfg.algo.batch_size, gens, device)
    nxt = data["next"]
    columns = {"observation": data["observation"].expand(members, *data["observation"].shape),
               "action": data["action"].expand(members, -1),
               "next_observation": nxt["observation"].expand(members, *nxt["observation"].shape),
               "reward": nxt["reward"].squeeze(-1).expand(members, -1),
               "terminated": nxt["terminated"].squeeze(-1).float().expand(members, -1)}
    learner.store(replay, columns)
    learner.learn(replay, 1)  # compiles, when asked
    scenes = cfg.env.batch_size or 64
    rows = data.shape[0] - data.shape[0] % scenes  # whole env steps: every store has one shape
    state = {"row": 0}

    def run(n: int) -> None:
        # as the trainer: one env step brings each member `scenes` transitions (the replay's cache of target values
        # gets theirs), then `scenes` updates (refreshing the cache after a target copy)
        losses = []
        for done in range(0, n, scenes):
            r = state["row"]
            learner.store(replay, {k: v[:, r:r + scenes] for k, v in columns.items()})
            state["row"] = (r + scenes) % rows
            losses += learner.learn(replay, min(scenes, n - done))[0]
        float(torch.stack(losses).sum())  # what the trainer reads back, once per batch of updates
        if device.type == "cuda":
            torch.cuda.synchronize()

    return run, learner.compile_seconds


def rate(run, n: int) -> float:
    t0 = time.perf_counter()
    run(n)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=positive_int, default=10)
    ap.add_argument("--curve", type=count_list, default=[],
                    help="extra member counts for the compiled curve, e.g. 1,10,100")
    ap.add_argument("--updates", type=positive_int, default=200)
    ap.add_argument("--rounds", type=positive_int, default=3)
    ap.add_argument("--threads", type=positive_int, default=1)
    ap.add_argument("--device", type=device_arg, default="cpu", help="the learner's device")
    ap.add_argument("--task", default="left", choices=list(TASKS))
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    cfg = compose_config(f"task={args.task}", "env.backend=batched", f"device={args.device}")
    data = transitions(cfg, cfg.algo.buffer_size)  # a full replay, as for most of a run (its cache is refreshed whole)
    print(f"recipe: {cfg.algo.name} {cfg.algo.encoder} {list(cfg.algo.num_cells)}, batch {cfg.algo.batch_size}, "
          f"{args.threads} thread(s), {device}; {args.rounds} rounds, medians", flush=True)
    k = args.members
    arms = {"single-run eager path (DQNLoss)": (single_path(cfg, data, device), 1, args.updates),
            "stacked K=1 compiled": (stacked(cfg, data, device, 1, True), 1, args.updates),
            f"stacked K={k} eager": (stacked(cfg, data, device, k, False), k, max(args.updates // 4, 20)),
            f"stacked K={k} compiled": (stacked(cfg, data, device, k, True), k, args.updates)}
    for extra in args.curve:
        arms[f"curve K={extra} compiled"] = (stacked(cfg, data, device, extra, True), extra, args.updates)
    for (run, _), _, n in arms.values():
        run(10)  # warm up
    rates: dict[str, list[float]] = {name: [] for name in arms}
    for _ in range(args.rounds):  # interleaved, so that a slow spell of the machine hits every arm alike
        for name, ((run, _), _, n) in arms.items():
            rates[name].append(rate(run, n))
    seed_rates = {}
    for name, ((_, compile_s), members, _) in arms.items():
        seed_rates[name] = statistics.median(rates[name]) * members
        extra = f" (compile {compile_s:.1f} s)" if compile_s is not None else ""
        print(f"{name:34s} {seed_rates[name]:8.1f} seed-updates/s{extra}; rounds: "
              + ", ".join(f"{r * members:.0f}" for r in rates[name]), flush=True)
    eager, k1 = seed_rates["single-run eager path (DQNLoss)"], seed_rates["stacked K=1 compiled"]
    k10 = seed_rates[f"stacked K={k} compiled"]
    print(f"updates_per_s_eager={eager:.1f} updates_per_s_compiled={k1:.1f} seed_updates_per_s_k{k}={k10:.1f} "
          f"speedup_k{k}={k10 / eager:.2f}")


if __name__ == "__main__":
    main()
