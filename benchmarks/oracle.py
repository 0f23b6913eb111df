"""A clairvoyant planner on the batched backend: how much better than always-accelerate can an agent do at all?

    python benchmarks/oracle.py [--tasks left,straight,right] [--episodes 300] [--wait 6] [--hypotheses 0]
                                [--observed [--rows N] [--see-behind]] [--targets known]
                                [--out results/oracle]

At every decision the planner copies each scene once per plan and plays the plans to the end of the episode in the
simulator itself: "hold action w (brake or keep speed) for k decisions, then accelerate", for k = 0..--wait
(k = 0 is always-accelerate). It takes the first action of the best plan (success first, then no collision, then
return) and plans again at the next decision. The copies replay the scene's future exactly (counter-based draws:
the same spawns, the same drivers), which no agent can know, so this is an upper reference, not a fair baseline;
and the plan family is small, so a cleverer planner could do better still.

`--hypotheses M` (M > 0) makes it fair in what it knows of the future: it plays each plan in M copies of the scene
whose futures are drawn afresh (new arrivals, their routes and drivers), whose vehicles not yet in the junction
head for an exit drawn anew (their route is what an observation cannot show) and whose drivers' IDM exponents are
drawn anew, and ranks plans by their mean score over the M. It still knows the traffic model and every vehicle's
position and speed, and replans every second, as an agent does.

`--observed` and `--targets` (with `--hypotheses`) take away what the agent's observation does not show of the
present too. With `--observed` the planner knows only the vehicles in the observation's rows (the ego's 14
nearest by default; `--rows N`, `--see-behind` as the observation options `vehicles_count`, `see_behind`), the
rest left off the road in its copies. With `--targets spawn` the other drivers' target speeds (8 m/s or so at
spawn, 0 while yielding, the speed limit after) are drawn anew as at spawn; with `--targets speed` each is taken
to be the vehicle's speed (a belief that reads them off the observation). Whether the planner still drives as
well says whether the observation holds what its decisions need (`results/oracle/observed/`).

`--rank-by-return GAMMA` ranks the plans by their return discounted by GAMMA instead (the paper's reward, which
also pays for speed): what a Q-learner with that discount maximises, so the success such a planner reaches is what
that objective asks of the agent.

The scenes are the batched evaluation's (`evaluation.py`, seed EVAL_SEED, one scene per episode). Writes
<out>/summary.json and summary.csv: per task, success / collision / time-out rates of the planner and of
always-accelerate on the same scenes; and <out>/<task>_scenes.json, the planner's outcome scene by scene.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import torch
from _common import add_overwrite, refuse_overwrite, summary_files, task_list, write_summary

from trl_torchrl.apps import discount, non_negative_int, positive_int
from trl_torchrl.envs.batched import dynamics as dyn
from trl_torchrl.envs.batched import geometry as geo
from trl_torchrl.envs.batched.dynamics import State
from trl_torchrl.envs.batched.env import BatchedIntersectionEnv
from trl_torchrl.envs.batched.sim import Simulator
from trl_torchrl.errors import ArgumentParser
from trl_torchrl.evaluation import EVAL_SEED

BRAKE, IDLE, ACCELERATE = 0, 1, 2


def plans(wait: int) -> list[tuple[int, int]]:
    """(hold action, decisions held) pairs; (ACCELERATE, 0) is always-accelerate."""
    return [(ACCELERATE, 0)] + [(w, k) for w in (BRAKE, IDLE) for k in range(1, wait + 1)]


def play_out(planner: Simulator, start: State, family: list[tuple[int, int]], steps: int,
             gamma: float = 1.0) -> dict[str, torch.Tensor]:
    """Outcome of every plan from `start` over `steps` decisions: [plans, scenes] success, crashed, return (its
    rewards discounted by `gamma` per decision)."""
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
        ret += torch.where(live, out["reward"].float(), 0.0) * gamma**j
        ended = live & (out["terminated"] | out["truncated"])
        success |= ended & out["success"]
        crashed |= ended & out["crashed"]
        finished |= ended
    return {k: v.view(n_plans, n) for k, v in (("success", success), ("crashed", crashed), ("return", ret))}


def hypotheses(start: State, m: int, decision: int, observer: Simulator | None = None,
               targets: str = "known") -> State:
    """M copies of every scene of `start` ([M * n] scenes, copy-major) with what an agent cannot observe drawn
    anew: the future (the scene key that draws arrivals), the exit of each vehicle still on its incoming lane and
    each driver's IDM exponent. The ego (slot 0) and everything observable are kept. With `observer`, only the
    vehicles its observation holds are: the others are left out of every copy, as if the road were empty there.
    `targets` other than "known": the other drivers' target speeds (which yielding and its release change) and
    yielding flags are not known either, none yielding until the regulation next looks (within half a second);
    "spawn": every copy draws the targets as spawns do (8 + N(0, 1) m/s); "speed": a vehicle's target is its
    speed, drawn as at spawn where it is below 1 m/s."""
    if observer is not None:
        start = start.clone()
        idx, present = observer.observed(start)
        seen = torch.zeros_like(start.alive)
        seen[:, 0] = True
        seen.scatter_(1, idx, present)
        start.alive &= seen
    copies = []
    for h in range(m):
        st = start.clone()
        st.key = dyn.mix32(start.key ^ dyn.mix32(torch.full_like(start.key, 0x5EED0000 + 1000 * decision + h)))
        slots = torch.arange(st.x.shape[1], device=st.x.device).expand_as(st.x)
        u_turn = dyn.uniform(st.key.unsqueeze(1), 2**30 + 2 * slots, torch.float64)
        u_delta = dyn.uniform(st.key.unsqueeze(1), 2**30 + 2 * slots + 1, st.delta.dtype)
        others = st.alive & (slots > 0)
        undecided = others & (st.stage == 0)
        origin = st.route[..., 0] // 5
        turn = torch.tensor([geo.RIGHT, geo.LEFT, geo.STRAIGHT], device=st.x.device)[(u_turn * 3).long().clamp(max=2)]
        route = torch.stack(geo.route_lanes(origin, turn), -1)
        st.route = torch.where(undecided.unsqueeze(-1), route, st.route)
        st.delta = torch.where(others, dyn.DELTA_RANGE[0] + (dyn.DELTA_RANGE[1] - dyn.DELTA_RANGE[0]) * u_delta,
                               st.delta)
        if targets != "known":
            target = 8.0 + dyn.normal(st.key.unsqueeze(1), 2**29 + slots, st.target_speed.dtype)
            if targets == "speed":
                target = torch.where(st.speed >= 1.0, st.speed, target)
            st.target_speed = torch.where(others, target, st.target_speed)
            st.yielding = st.yielding & ~others
        copies.append(st)
    return State.cat(copies)


def best_actions(planner: Simulator, start: State, family: list[tuple[int, int]], steps: int, m: int = 0,
                 decision: int = 0, gamma: float | None = None, observer: Simulator | None = None,
                 targets: str = "known") -> torch.Tensor:
    """The first action of each scene's best plan from `start` (success first, then no collision, then return;
    with `gamma`, by the return discounted by it alone: what a Q-learner maximises); with `m` hypotheses, by the
    mean score over them (`observer`, `targets`: see `hypotheses`)."""
    n = start.x.shape[0]
    outcome = play_out(planner, hypotheses(start, m, decision, observer, targets) if m else start, family, steps,
                       1.0 if gamma is None else gamma)
    score = (100.0 * outcome["success"] + 10.0 * ~outcome["crashed"] + outcome["return"] if gamma is None
             else outcome["return"])
    if m:
        score = score.view(len(family), m, n).mean(1)
    best = score.argmax(0)  # ties go to the earlier plan: accelerate first, then the shortest wait
    w, k = torch.tensor([p[0] for p in family])[best], torch.tensor([p[1] for p in family])[best]
    return torch.where(k > 0, w, ACCELERATE)


def run(task: str, episodes: int, wait: int, m: int = 0, gamma: float | None = None,
        observation: dict | None = None, targets: str = "known") -> dict:
    """`observation` (with `m`): the planner knows only the vehicles an observation with these settings (e.g.
    vehicles_count, see_behind) holds; `targets` (with `m`): see `hypotheses`."""
    env = BatchedIntersectionEnv(task, batch_size=episodes, seed=EVAL_SEED)
    env.reset()
    sim, family = env.sim, plans(wait)
    observer = None if observation is None else Simulator(dataclasses.replace(sim.cfg, **observation), 1)
    planner = Simulator(sim.cfg, episodes * len(family) * max(m, 1))
    horizon = int(sim.cfg.duration)
    base = play_out(planner, sim.state, family[:1], horizon)  # always-accelerate on the same scenes
    finished = torch.zeros(episodes, dtype=torch.bool)
    success, crashed = torch.zeros_like(finished), torch.zeros_like(finished)
    ret = torch.zeros(episodes)
    t0 = time.perf_counter()
    for t in range(horizon):
        out = sim.step(best_actions(planner, sim.state, family, horizon - t, m, t, gamma, observer, targets))
        ret += torch.where(finished, 0.0, out["reward"].float())
        ended = ~finished & (out["terminated"] | out["truncated"])
        success |= ended & out["success"]
        crashed |= ended & out["crashed"]
        finished |= ended
        if bool(finished.all()):
            break
    n = float(episodes)
    return {
        "task": task, "episodes": episodes, "plans": len(family), "hypotheses": m,
        "knows": "all vehicles" if observer is None else
        f"observed: {observer.cfg.vehicles_count} rows, see_behind {observer.cfg.see_behind}",
        "target_speeds": targets,
        "rank": "success" if gamma is None else f"return (gamma {gamma:g})",
        "wall_s": round(time.perf_counter() - t0, 1),
        "planner_success": float(success.sum()) / n, "planner_collision": float(crashed.sum()) / n,
        "planner_timeout": float((~success & ~crashed).sum()) / n, "planner_return": float(ret.mean()),
        "accelerate_success": float(base["success"].sum()) / n,
        "accelerate_collision": float(base["crashed"].sum()) / n,
        "scene_success": success.int().tolist(), "scene_crashed": crashed.int().tolist(),
    }


def main() -> None:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", type=task_list, default="left,straight,right")
    parser.add_argument("--episodes", type=positive_int, default=300)
    parser.add_argument("--wait", type=non_negative_int, default=6, help="longest hold of a plan, in decisions")
    parser.add_argument("--hypotheses", type=non_negative_int, default=0,
                        help="M > 0: rank plans over M futures drawn afresh, not the scene's own (see above)")
    parser.add_argument("--rank-by-return", type=discount, metavar="GAMMA", default=None,
                        help="rank plans by their return discounted by GAMMA alone (the agent's objective), "
                             "not by success first")
    parser.add_argument("--observed", action="store_true",
                        help="with --hypotheses: the planner knows only the vehicles the agent's observation holds")
    parser.add_argument("--rows", type=positive_int, default=None,
                        help="with --observed: the observation's rows (vehicles_count, the ego's included)")
    parser.add_argument("--see-behind", action="store_true",
                        help="with --observed: the observation holds vehicles behind the ego too")
    parser.add_argument("--targets", choices=("known", "spawn", "speed"), default="known",
                        help="with --hypotheses: what the planner takes the drivers' target speeds for (see above)")
    parser.add_argument("--out", default="results/oracle")
    add_overwrite(parser)
    args = parser.parse_args()
    hidden = args.observed or args.targets != "known"
    if (args.rows or args.see_behind) and not args.observed or hidden and not args.hypotheses:
        parser.error("--rows and --see-behind need --observed, and --observed and --targets need --hypotheses M")
    out = Path(args.out)
    refuse_overwrite([*summary_files(out), *(out / f"{t}_scenes.json" for t in args.tasks)], args.overwrite)
    observation = None
    if args.observed:
        observation = {"see_behind": args.see_behind} | ({"vehicles_count": args.rows} if args.rows else {})
    torch.set_num_threads(1)
    rows = []
    for task in args.tasks:
        rows.append(run(task, args.episodes, args.wait, args.hypotheses, args.rank_by_return, observation,
                        args.targets))
        r = rows[-1]
        print(f"{task}: planner success {r['planner_success']:.3f} (collision {r['planner_collision']:.3f}, "
              f"time-out {r['planner_timeout']:.3f}, return {r['planner_return']:.2f}) "
              f"vs always-accelerate {r['accelerate_success']:.3f} over {r['episodes']} scenes, {r['wall_s']} s",
              flush=True)
    scenes = {r["task"]: {k: r.pop(k) for k in ("scene_success", "scene_crashed")} for r in rows}
    write_summary(args.out, rows)
    for task, outcome in scenes.items():  # scene by scene, for comparisons with agents on the same scenes
        (out / f"{task}_scenes.json").write_text(json.dumps(outcome) + "\n")


if __name__ == "__main__":
    main()
