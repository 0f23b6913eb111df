r"""Whom does the agent collide with, and was that vehicle in its observation? Each network's collisions, replayed.

    python benchmarks/collisions.py --task left --episodes 300 --out results/ceiling/collisions \
        --ensemble results/ceiling/ensemble/left.json --planner results/oracle/fair_m8/left_scenes.json \
        runs/ceiling/average_k10/left_dueling_scratch_seed?/checkpoints/last.pt

Every network plays the first `--episodes` fixed batched evaluation scenes greedily, decision by decision, and each
scene's first episode is kept up to its end (no reset), so the vehicle the ego hit is still there: the one whose
collision flag rose in the same decision. For each collision: where the other vehicle came from (relative to the
ego's approach: the left turn leads into the road `from the left` comes from), what it was doing (its turn), where
both were (before / in / after the junction), and whether it was among the rows of the ego's observation at the
ego's last decision, and if not, why not (more than 10 m behind the ego along the ego's lane, highway-env's
`see_behind=False`; or beyond the 14 nearest); and when the collision became unavoidable: from the state at each
earlier decision of the episode, whether some plan of `oracle.py`'s family (hold brake or keep speed for up to
`--wait` decisions, then accelerate; clairvoyant: the scene's own future) still reaches the exit, and where the ego
was at the last decision from which one did (`last_chance`: 1 = the decision just before the collision). With
`--ensemble` (ensemble.py's <task>.json, the same networks and scenes) and `--planner`, the collisions are also
counted in the scenes most networks fail and the planner solves: the failures a fair planner shows avoidable.
Writes <out>/<task>.json.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import torch
from _common import add_overwrite, one_line_errors, refuse_overwrite
from oracle import play_out, plans
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import step_mdp
from transfer_agreement import PLACES, place_of, place_of_ego

from trl_torchrl.apps import non_negative_int, positive_int
from trl_torchrl import checkpoint
from trl_torchrl.config import env_overrides_from
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.envs.batched import geometry as geo
from trl_torchrl.envs.batched.dynamics import State
from trl_torchrl.envs.batched.sim import SEE_BEHIND, Simulator
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.evaluation import EVAL_SEED
from trl_torchrl.transfer import load_expert

# the partner's approach relative to the ego's (corner of its incoming lane minus the ego's, mod 4): a left turn
# from corner c exits on corner c + 1's road (geo.destination_corner), which is the ego's left
APPROACHES = ("same road", "from the left", "oncoming", "from the right")
TURNS = {geo.RIGHT: "right", geo.LEFT: "left", geo.STRAIGHT: "straight"}


def last_chance(sim, history: list[State], found: list[dict | None], wait: int, back: int) -> None:
    """Adds to each collision how many decisions before it success was last reachable: from the state at each of
    the `back` decisions before it, whether some plan of oracle.py's family (clairvoyant: the scene's own future)
    still succeeds, and where the ego was at the latest such decision (None: not within `back`)."""
    family, horizon = plans(wait), int(sim.cfg.duration)
    for r in (r for r in found if r is not None):
        r["reachable_k_before"], r["last_chance"], r["last_chance_place"] = [], None, None
    for k in range(1, back + 1):
        todo = [(b, r) for b, r in enumerate(found) if r is not None and r["decision"] - k >= 0]
        if not todo:
            break
        start = State.cat([history[r["decision"] - k].index(torch.tensor([b])) for b, r in todo])
        planner = Simulator(sim.cfg, len(todo) * len(family))
        steps = horizon - min(r["decision"] - k for _, r in todo)
        can = play_out(planner, start, family, steps)["success"].any(0)
        places = place_of_ego(start)
        for (b, r), ok, where in zip(todo, can.tolist(), places.tolist()):
            r["reachable_k_before"].append(ok)
            if ok and r["last_chance"] is None:
                r["last_chance"], r["last_chance_place"] = k, PLACES[where]


def collisions(policy: TensorDictModuleBase, env, wait: int = 6, back: int = 15
               ) -> tuple[list[dict | None], list[int]]:
    """Per scene: its first episode's collision (None: none; with its `last_chance`) and whether it succeeded."""
    sim, n = env.base_env.sim, env.batch_size.numel()
    env.set_seed(EVAL_SEED)
    td = env.reset()
    ended = torch.zeros(n, dtype=torch.bool)
    found: list[dict | None] = [None] * n
    history: list[State] = []  # the state at each decision
    success = [0] * n
    with torch.no_grad():
        for t in range(int(env.base_env.cfg.duration)):
            st = sim.state
            slots, present = sim.observed(st)
            seen = torch.zeros_like(st.alive).scatter_(1, slots, present)  # [B, N] in the observation's rows
            ahead = sim.along_ego_lane(st)
            hidden_behind, was_crashed = (ahead <= -SEE_BEHIND) & st.alive, st.crashed.clone()
            history.append(st.clone())
            ego_place = place_of_ego(st)
            td = env.step(policy(td))
            nxt, st = td["next"], sim.state
            for b in ((nxt["done"].view(-1)) & ~ended).nonzero().view(-1).tolist():
                success[b] = int(nxt["success"].view(-1)[b])
                if not bool(nxt["crashed"].view(-1)[b]):
                    continue
                hit = st.crashed[b] & ~was_crashed[b]
                hit[0] = False
                if not hit.any():  # into a vehicle that had crashed before
                    hit = st.crashed[b].clone()
                    hit[0] = False
                p = int(hit.nonzero()[0])
                rel = int((st.route[b, p, 0] // 5 - st.route[b, 0, 0] // 5) % 4)
                found[b] = {"decision": t + 1, "approach": APPROACHES[rel], "turn": TURNS[int(st.route[b, p, 1] % 5)],
                            "ego_place": PLACES[int(ego_place[b])],
                            "other_place": PLACES[int(place_of(st.index(torch.tensor([b])), torch.tensor([p]))[0])],
                            "seen": bool(seen[b, p]), "other_ahead": bool(ahead[b, p] > 0),
                            "hidden_behind": bool(hidden_behind[b, p] & ~seen[b, p]),
                            "ego_speed": float(st.speed[b, 0]), "other_speed": float(st.speed[b, p]),
                            "other_yielding": bool(st.yielding[b, p])}
            ended |= nxt["done"].view(-1)
            if ended.all():
                break
            td = step_mdp(td)
    last_chance(sim, history, found, wait, back)
    return found, success


def tally(records: list[dict]) -> dict:
    def share(key: str) -> dict[str, int]:
        return dict(Counter(str(r[key]) for r in records).most_common())

    return {"collisions": len(records), "seen_at_last_decision": sum(r["seen"] for r in records),
            "hidden_behind": sum(r["hidden_behind"] for r in records),
            "hidden_among_too_many": sum(not r["seen"] and not r["hidden_behind"] for r in records),
            "approach": share("approach"), "turn": share("turn"),
            "approach_turn": dict(Counter(f"{r['approach']}, {r['turn']}" for r in records).most_common()),
            "ego_place": share("ego_place"), "other_place": share("other_place"),
            "other_yielding": sum(r["other_yielding"] for r in records),
            "other_ahead_at_last_decision": sum(r["other_ahead"] for r in records),
            # decisions before the collision at which success was last reachable (clairvoyantly); None: never
            "last_chance": {str(k): v for k, v in sorted(Counter(r["last_chance"] for r in records).items(),
                                                         key=lambda kv: kv[0] or 99)},
            "last_chance_place": share("last_chance_place"),
            "ego_speed_mean": sum(r["ego_speed"] for r in records) / max(1, len(records)),
            "other_speed_mean": sum(r["other_speed"] for r in records) / max(1, len(records))}


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--task", required=True, choices=list(TASKS))
    parser.add_argument("--episodes", type=positive_int, default=300)
    parser.add_argument("--ensemble", help="ensemble.py's <task>.json for the same networks and scenes")
    parser.add_argument("--planner", help="with --ensemble: a planner's <task>_scenes.json (benchmarks/oracle.py)")
    parser.add_argument("--wait", type=non_negative_int, default=6,
                        help="the planner's longest hold, in decisions (oracle.py's)")
    parser.add_argument("--out", default="results/ceiling/collisions")
    add_overwrite(parser)
    args = parser.parse_args()
    if args.planner and not args.ensemble:
        parser.error("--planner needs --ensemble (which scenes most networks fail)")
    out_path = Path(args.out) / f"{args.task}.json"
    refuse_overwrite([out_path], args.overwrite)
    torch.set_num_threads(1)
    with one_line_errors():  # every network loaded before the first one plays
        env_cfg = checkpoint.load(args.checkpoints[0])["config"]["env"]
        env = make_env(args.task, seed=EVAL_SEED, action=env_cfg["action"], backend="batched",
                       batch_size=args.episodes, **env_overrides_from(env_cfg))
        policies = [load_expert(path, env, env_cfg["action"], torch.device("cpu"))[0] for path in args.checkpoints]
    per_net = []
    for path, policy in zip(args.checkpoints, policies):
        found, success = collisions(policy, env, args.wait, int(env.base_env.cfg.duration))
        per_net.append((found, success))
        print(f"{path}: success {sum(success) / args.episodes:.3f}, collisions {sum(f is not None for f in found)}",
              flush=True)
    env.close()
    result = {"task": args.task, "episodes": args.episodes, "networks": args.checkpoints,
              "network_success": [sum(s) / args.episodes for _, s in per_net]}
    everything = [f for found, _ in per_net for f in found if f is not None]
    result["all_scenes"] = tally(everything)
    if args.ensemble:
        ens = json.loads(Path(args.ensemble).read_text())
        if ens["networks"] != args.checkpoints or ens["episodes"] != args.episodes:
            parser.error(f"{args.ensemble} is for other networks or scenes: give the same checkpoints and --episodes")
        # the same episodes as ensemble.py's (run_episodes): the replay is checked against them
        if [round(s, 6) for s in ens["network_success"]] != [round(s, 6) for s in result["network_success"]]:
            fail("the replayed episodes differ from ensemble.py's: the two must play the same scenes")
        common = [k > len(args.checkpoints) / 2 for k in ens["scene_failed_by"]]
        result["scenes_most_networks_fail"] = tally([f for found, _ in per_net for f, c in zip(found, common)
                                                     if f is not None and c])
        if args.planner:
            solved = json.loads(Path(args.planner).read_text())["scene_success"][: args.episodes]
            result["planner"] = args.planner
            result["scenes_most_networks_fail_planner_solves"] = tally(
                [f for found, _ in per_net for f, c, s in zip(found, common, solved) if f is not None and c and s])
            result["scenes_most_networks_fail_planner_fails"] = tally(
                [f for found, _ in per_net for f, c, s in zip(found, common, solved) if f is not None and c and not s])
    Path(args.out).mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(result, indent=1) + "\n")
    a = result["all_scenes"]
    print(f"{args.task}: {a['collisions']} collisions, the other vehicle seen at the last decision in "
          f"{a['seen_at_last_decision']}, hidden behind in {a['hidden_behind']}; {a['approach_turn']} -> {out_path}")


if __name__ == "__main__":
    main()
