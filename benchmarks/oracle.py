"""A clairvoyant planner on the batched backend: how much better than always-accelerate can an agent do at all?

    python benchmarks/oracle.py [--tasks left,straight,right] [--episodes 300] [--wait 6] [--out results/oracle]

At every decision the planner copies each scene once per plan and plays the plans to the end of the episode in the
simulator itself: "hold action w (brake or keep speed) for k decisions, then accelerate", for k = 0..--wait
(k = 0 is always-accelerate). It takes the first action of the best plan (success first, then no collision, then
return) and plans again at the next decision. The copies replay the scene's future exactly (counter-based draws:
the same spawns, the same drivers), which no agent can know, so this is an upper reference, not a fair baseline;
and the plan family is small, so a cleverer planner could do better still.

The scenes are the batched evaluation's (`evaluation.py`, seed EVAL_SEED, one scene per episode). Writes
<out>/summary.json and summary.csv: per task, success / collision / time-out rates of the planner and of
always-accelerate on the same scenes.
"""

from __future__ import annotations

import argparse
import time

import torch
from _common import write_summary

from trl_torchrl.envs.batched.dynamics import State
from trl_torchrl.envs.batched.env import BatchedIntersectionEnv
from trl_torchrl.envs.batched.sim import Simulator
from trl_torchrl.evaluation import EVAL_SEED

BRAKE, IDLE, ACCELERATE = 0, 1, 2


def plans(wait: int) -> list[tuple[int, int]]:
    """(hold action, decisions held) pairs; (ACCELERATE, 0) is always-accelerate."""
    return [(ACCELERATE, 0)] + [(w, k) for w in (BRAKE, IDLE) for k in range(1, wait + 1)]


def play_out(planner: Simulator, start: State, family: list[tuple[int, int]], steps: int) -> dict[str, torch.Tensor]:
    """Outcome of every plan from `start` over `steps` decisions: [plans, scenes] success, crashed, return."""
    n_plans, n = len(family), start.x.shape[0]
    planner.state = State.cat([start.clone() for _ in family])
    hold = torch.tensor([w for w, _ in family]).repeat_interleave(n)
    held = torch.tensor([k for _, k in family]).repeat_interleave(n)
    finished = torch.zeros(n_plans * n, dtype=torch.bool)
    success, crashed = torch.zeros_like(finished), torch.zeros_like(finished)
    ret = torch.zeros(n_plans * n)
    for j in range(steps):
        out = planner.step(torch.where(held > j, hold, ACCELERATE))
        live = ~finished
        ret += torch.where(live, out["reward"].float(), 0.0)
        ended = live & (out["terminated"] | out["truncated"])
        success |= ended & out["success"]
        crashed |= ended & out["crashed"]
        finished |= ended
    return {k: v.view(n_plans, n) for k, v in (("success", success), ("crashed", crashed), ("return", ret))}


def best_actions(planner: Simulator, start: State, family: list[tuple[int, int]], steps: int) -> torch.Tensor:
    """The first action of each scene's best plan from `start` (success first, then no collision, then return)."""
    outcome = play_out(planner, start, family, steps)
    score = 100.0 * outcome["success"] + 10.0 * ~outcome["crashed"] + outcome["return"]
    best = score.argmax(0)  # ties go to the earlier plan: accelerate first, then the shortest wait
    w, k = torch.tensor([p[0] for p in family])[best], torch.tensor([p[1] for p in family])[best]
    return torch.where(k > 0, w, ACCELERATE)


def run(task: str, episodes: int, wait: int) -> dict:
    env = BatchedIntersectionEnv(task, batch_size=episodes, seed=EVAL_SEED)
    env.reset()
    sim, family = env.sim, plans(wait)
    planner = Simulator(sim.cfg, episodes * len(family))
    horizon = int(sim.cfg.duration)
    base = play_out(planner, sim.state, family[:1], horizon)  # always-accelerate on the same scenes
    finished = torch.zeros(episodes, dtype=torch.bool)
    success, crashed = torch.zeros_like(finished), torch.zeros_like(finished)
    t0 = time.perf_counter()
    for t in range(horizon):
        out = sim.step(best_actions(planner, sim.state, family, horizon - t))
        ended = ~finished & (out["terminated"] | out["truncated"])
        success |= ended & out["success"]
        crashed |= ended & out["crashed"]
        finished |= ended
        if bool(finished.all()):
            break
    n = float(episodes)
    return {
        "task": task, "episodes": episodes, "plans": len(family), "wall_s": round(time.perf_counter() - t0, 1),
        "planner_success": float(success.sum()) / n, "planner_collision": float(crashed.sum()) / n,
        "planner_timeout": float((~success & ~crashed).sum()) / n,
        "accelerate_success": float(base["success"].sum()) / n, "accelerate_collision": float(base["crashed"].sum()) / n,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="left,straight,right")
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--wait", type=int, default=6, help="longest hold of a plan, in decisions")
    parser.add_argument("--out", default="results/oracle")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = []
    for task in args.tasks.split(","):
        rows.append(run(task, args.episodes, args.wait))
        r = rows[-1]
        print(f"{task}: planner success {r['planner_success']:.3f} (collision {r['planner_collision']:.3f}, "
              f"time-out {r['planner_timeout']:.3f}) vs always-accelerate {r['accelerate_success']:.3f} "
              f"over {r['episodes']} scenes, {r['wall_s']} s", flush=True)
    write_summary(args.out, rows)


if __name__ == "__main__":
    main()
