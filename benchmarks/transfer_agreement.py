"""Why the paper's transfer can hurt: each source task's experts against a clairvoyant planner on a target task.

    python benchmarks/transfer_agreement.py [--runs runs/paper/paper_training] [--algos dueling,dqn] [--seeds 0-9]
        [--episodes 200] [--out results/transfer_agreement]

A planner drives each target task's batched evaluation scenes. At every decision it values each of the three
actions by playing it for one decision and then the best plan of `oracle.py`'s family ("hold brake or keep speed
for k decisions, then accelerate") to the end of the episode, in copies of the scene (which replay its future
exactly: clairvoyant, an upper reference), and takes the best (success first, then no collision, then return).
At the same decisions each expert (the best.pt of the IV.A from-scratch runs of each source task, the networks that
IV.B's transfer runs follow) is asked for its greedy action on the same observation. Per (algo, source, target) and
place of the ego (`before`: on its incoming lane, `in`: on the junction's turn lane, `after`: on its exit lane):
  agree       the share of decisions where the expert picks the planner's action
  faster      the share where it picks a faster one (actions: brake < keep speed < accelerate), `slower` the reverse
  fatal       among decisions where the planner can still succeed, the share where the expert's action makes success
              unreachable (no plan of the family succeeds after it): the advice that loses the episode
The source = target rows are the reference. Beside it, each expert's own success when it drives the target's
scenes (zero-shot, no planner): what following its advice can give.

Writes <out>/agreement.csv (one row per algo, source, target, place: means over the seeds, with the seeds' min and
max of `fatal`), <out>/zero_shot.csv and <out>/summary.json.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import torch
from _common import add_overwrite, refuse_overwrite
from oracle import play_out, plans

from trl_torchrl import checkpoint
from trl_torchrl.apps import non_negative_int, positive_int, seed_list
from trl_torchrl.config import env_overrides_from
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.envs.batched.dynamics import State
from trl_torchrl.envs.batched.sim import Simulator
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.evaluation import EVAL_SEED, checkpoint_episodes, summarize
from trl_torchrl.runs import finished_runs
from trl_torchrl.transfer import load_expert

PLACES = ("before", "in", "after")


def experts(runs: Path, algos: list[str], seeds: list[int]) -> dict[tuple[str, str, int], Path]:
    """(algo, source, seed) -> best.pt of that IV.A run."""
    found = {}
    for run_dir, meta in finished_runs(runs):
        if meta["algo"] in algos and meta["seed"] in seeds and not meta["transfer"]["source"]:
            found[(meta["algo"], meta["task"], meta["seed"])] = run_dir / "checkpoints" / "best.pt"
    return found


def place_of(state, slot: torch.Tensor) -> torch.Tensor:
    """0 before the junction, 1 in it, 2 after it: which lane of its route vehicle `slot` of each scene is on."""
    lane = state.lane.gather(1, slot[:, None]).squeeze(1)
    route = state.route.gather(1, slot[:, None, None].expand(-1, 1, 3)).squeeze(1)
    return torch.where(lane == route[:, 0], 0, torch.where(lane == route[:, 1], 1, 2))


def place_of_ego(state) -> torch.Tensor:
    """`place_of` the ego (slot 0) of each scene."""
    return place_of(state, torch.zeros(state.lane.shape[0], dtype=torch.long, device=state.lane.device))


def action_values(stepper: Simulator, planner: Simulator, start: State, family, steps: int
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """[3, scenes] score of each action (played once, then the family's best plan) and whether it can succeed."""
    n = start.x.shape[0]
    stepper.state = State.cat([start.clone() for _ in range(3)])
    out = stepper.step(torch.arange(3).repeat_interleave(n))
    ended = out["terminated"] | out["truncated"]
    now = 100.0 * out["success"] + 10.0 * ~out["crashed"]
    if steps > 1:
        outcome = play_out(planner, stepper.state, family, steps - 1)
        later = (100.0 * outcome["success"] + 10.0 * ~outcome["crashed"] + outcome["return"]).max(0).values
        can = torch.where(ended, out["success"], outcome["success"].any(0))
    else:
        later, can = now, out["success"]
    score = out["reward"].float() + torch.where(ended, now, later)
    return score.view(3, n), can.view(3, n)


def agreement(target: str, paths: dict[tuple[str, str, int], Path], episodes: int, wait: int) -> dict:
    """Counts [expert, place] of planner decisions, agreements, both kinds of disagreement, and fatal advice."""
    env_cfg = checkpoint.load(next(iter(paths.values())))["config"]["env"]
    env = make_env(target, seed=EVAL_SEED, action=env_cfg["action"], backend="batched", batch_size=episodes,
                   **env_overrides_from(env_cfg))
    policies = [load_expert(p, env, env_cfg["action"], torch.device("cpu"))[0] for p in paths.values()]
    sim, family = env.base_env.sim, plans(wait)
    stepper, planner = Simulator(sim.cfg, 3 * episodes), Simulator(sim.cfg, 3 * episodes * len(family))
    horizon = int(sim.cfg.duration)
    shape = (len(policies), len(PLACES))
    counts = {k: torch.zeros(shape) for k in ("decisions", "agree", "faster", "slower", "reachable", "fatal")}
    td = env.reset()
    live = torch.ones(episodes, dtype=torch.bool)
    scenes = torch.arange(episodes)
    for t in range(horizon):
        score, can = action_values(stepper, planner, sim.state, family, horizon - t)
        plan = score.flip(0).argmax(0)
        plan = 2 - plan  # ties go to the faster action, as the oracle's accelerate-first order
        place = torch.nn.functional.one_hot(place_of_ego(sim.state), len(PLACES)).float() * live[:, None].float()
        reachable = can[plan, scenes]
        with torch.no_grad():
            for i, policy in enumerate(policies):
                action = policy(td.select("observation").clone()).get("action")
                for key, hit in (("decisions", torch.ones_like(reachable)), ("agree", action == plan),
                                 ("faster", action > plan), ("slower", action < plan), ("reachable", reachable),
                                 ("fatal", reachable & ~can[action, scenes])):
                    counts[key][i] += (hit.float()[:, None] * place).sum(0)
        td = env.step(td.set("action", plan))
        live &= ~td.get(("next", "done")).reshape(-1)
        td = td.get("next").exclude("reward", "done", "terminated", "truncated")
        if not bool(live.any()):
            break
    env.close()
    return counts


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, default=Path("runs/paper/paper_training"), help="IV.A's runs")
    parser.add_argument("--algos", default="dueling,dqn")
    parser.add_argument("--seeds", type=seed_list, default="0-9", help="expert seeds: '0-9' or '0,1,2'")
    parser.add_argument("--episodes", type=positive_int, default=200, help="target scenes the planner drives")
    parser.add_argument("--wait", type=non_negative_int, default=6, help="the planner's longest hold, in decisions")
    parser.add_argument("--out", type=Path, default=Path("results/transfer_agreement"))
    add_overwrite(parser)
    args = parser.parse_args()
    refuse_overwrite([args.out / n for n in ("agreement.csv", "zero_shot.csv", "summary.json")], args.overwrite)
    torch.set_num_threads(1)
    paths = experts(args.runs, args.algos.split(","), args.seeds)
    if not paths:
        fail(f"no finished IV.A runs of {args.algos} under {args.runs}: pass --runs")
    keys = list(paths)
    rows, zero_shot = [], []
    for target in TASKS:
        t0 = time.perf_counter()
        counts = agreement(target, paths, args.episodes, args.wait)
        for algo in sorted({k[0] for k in keys}):
            for source in TASKS:
                idx = [i for i, k in enumerate(keys) if k[:2] == (algo, source)]
                for p, place in enumerate(PLACES):
                    n = counts["decisions"][idx, p]
                    share = {k: counts[k][idx, p] / n.clamp(min=1) for k in ("agree", "faster", "slower")}
                    share["fatal"] = counts["fatal"][idx, p] / counts["reachable"][idx, p].clamp(min=1)
                    rows.append({"algo": algo, "source": source, "target": target, "place": place,
                                 "seeds": len(idx), "decisions": int(n.sum()),
                                 **{k: round(float(v.mean()), 4) for k, v in share.items()},
                                 "fatal_min": round(float(share["fatal"].min()), 4),
                                 "fatal_max": round(float(share["fatal"].max()), 4)})
                success = [summarize(checkpoint_episodes(paths[keys[i]], target, args.episodes, "batched")[0])
                           ["success_rate"] for i in idx]
                zero_shot.append({"algo": algo, "source": source, "target": target, "seeds": len(idx),
                                  "episodes": args.episodes, "success_mean": round(sum(success) / len(success), 4),
                                  "success_min": min(success), "success_max": max(success)})
                print(f"{algo:7s} {source:8s} -> {target:8s} agree/fatal " + "  ".join(
                    f"{r['place']} {r['agree']:.2f}/{r['fatal']:.2f}" for r in rows[-3:]) +
                      f"  zero-shot success {zero_shot[-1]['success_mean']:.2f}", flush=True)
        print(f"target {target}: {time.perf_counter() - t0:.0f} s", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    for name, table in (("agreement.csv", rows), ("zero_shot.csv", zero_shot)):
        with (args.out / name).open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(table[0]))
            writer.writeheader()
            writer.writerows(table)
    (args.out / "summary.json").write_text(json.dumps({"episodes": args.episodes, "seeds": args.seeds,
                                                        "wait": args.wait, "agreement": rows, "zero_shot": zero_shot},
                                                       indent=1))
    print(f"wrote {args.out}/agreement.csv, zero_shot.csv, summary.json")


if __name__ == "__main__":
    main()
