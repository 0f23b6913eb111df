r"""Do the seeds of one recipe fail on the same scenes? Each network, and the mean of their Q-values as one policy.

    python benchmarks/ensemble.py --task left --episodes 300 --out results/ceiling/ensemble \
        --planner results/oracle/left_scenes.json --planner results/oracle/fair_m8/left_scenes.json \
        runs/ceiling/average_k10/left_dueling_scratch_seed{0..9}/checkpoints/last.pt

Every network plays the same first `--episodes` fixed batched evaluation scenes greedily (`evaluation.py`), then a
policy that takes the action of the highest mean Q-value over all of them. If the seeds' failures were independent
draws, the mean of ten estimates would fail less often than any one; if the seeds fail on the same scenes, it does
not. Writes <out>/<task>.json: per network success, the ensemble's, how many networks fail each scene and where
the ego was at its last decision before each collision; with `--planner`, how those scenes fare under each planner
(`benchmarks/oracle.py`, the same scenes).
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from _common import add_overwrite, one_line_errors, refuse_overwrite
from tensordict.nn import TensorDictModuleBase
from transfer_agreement import PLACES, place_of_ego

from trl_torchrl.apps import positive_int
from trl_torchrl import checkpoint
from trl_torchrl.config import env_overrides_from
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.errors import ArgumentParser
from trl_torchrl.evaluation import EVAL_SEED, run_episodes, summarize
from trl_torchrl.transfer import load_expert


class Placed(TensorDictModuleBase):
    """A policy that notes, at every decision, where each scene's ego is (`place_of_ego`)."""

    in_keys, out_keys = ["observation"], ["action"]

    def __init__(self, policy, env) -> None:
        super().__init__()
        self.policy, self.sim, self.places = policy, env.base_env.sim, []

    def forward(self, td):
        self.places.append(place_of_ego(self.sim.state))
        return self.policy(td)


def play(policy, env, episodes: int) -> tuple[list[dict], torch.Tensor]:
    """run_episodes' records, and per scene where the ego was at its last decision (before / in / after the
    junction)."""
    placed = Placed(policy, env)
    records = run_episodes(env, placed, episodes)
    places = torch.stack(placed.places)  # [decisions, scenes]
    return records, places.gather(0, torch.tensor([e["length"] - 1 for e in records])[None]).squeeze(0)


class MeanQ(TensorDictModuleBase):
    """Greedy in the mean of the networks' action values."""

    in_keys, out_keys = ["observation"], ["action"]

    def __init__(self, policies: list) -> None:
        super().__init__()
        self.qnets = [p[0] for p in policies]  # make_greedy_policy: the Q-net, then the argmax

    def forward(self, td):
        values = torch.stack([q(td.clone())["action_value"] for q in self.qnets]).mean(0)
        return td.set("action", values.argmax(-1))


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--task", required=True, choices=list(TASKS))
    parser.add_argument("--episodes", type=positive_int, default=300)
    parser.add_argument("--planner", action="append", default=[], help="a planner's outcomes on the same scenes "
                        "(benchmarks/oracle.py's <task>_scenes.json), to set beside the scenes the networks fail; "
                        "repeat it for several")
    parser.add_argument("--out", default="results/ceiling/ensemble")
    add_overwrite(parser)
    args = parser.parse_args()
    out_path = Path(args.out) / f"{args.task}.json"
    refuse_overwrite([out_path], args.overwrite)
    torch.set_num_threads(1)
    solved = {path: torch.tensor(json.loads(Path(path).read_text())["scene_success"][: args.episodes]) == 1
              for path in args.planner}
    for path, s in solved.items():
        if len(s) < args.episodes:
            parser.error(f"{path} has {len(s)} scenes, fewer than --episodes {args.episodes}: run oracle.py with "
                         f"--episodes {args.episodes} or lower --episodes")
    with one_line_errors():
        env_cfg = checkpoint.load(args.checkpoints[0])["config"]["env"]
        # one env for every policy: run_episodes seeds it back to the first scene each time
        env = make_env(args.task, seed=EVAL_SEED, backend="batched", batch_size=args.episodes,
                       **env_overrides_from(env_cfg))
        policies = [load_expert(p, env, env_cfg["action"], torch.device("cpu"))[0] for p in args.checkpoints]
    played = [play(p, env, args.episodes) for p in policies]
    per_net = [[e["success"] for e in eps] for eps, _ in played]
    crashes = torch.tensor([[e["crashed"] for e in eps] for eps, _ in played])  # [networks, scenes]
    last_place = torch.stack([places for _, places in played])  # [networks, scenes]
    mean_q = run_episodes(env, MeanQ(policies), args.episodes)
    env.close()
    n = len(per_net)
    fails = 1 - torch.tensor(per_net)  # [networks, scenes]

    def share_in_common(f: torch.Tensor) -> float:  # of all failures, the share in scenes most networks fail
        by = f.sum(0)
        return float(by[by > n / 2].sum() / by.sum().clamp(min=1))

    gen = torch.Generator().manual_seed(0)
    # the null: each network keeps its own failure rate, but on scenes drawn independently of the others'
    independent = sum(share_in_common(torch.stack([r[torch.randperm(len(r), generator=gen)] for r in fails]))
                      for _ in range(200)) / 200
    failed_by = fails.sum(0).tolist()
    out = {
        "task": args.task, "episodes": args.episodes, "networks": args.checkpoints,
        "network_success": [sum(s) / args.episodes for s in per_net],
        "network_success_mean": sum(map(sum, per_net)) / (n * args.episodes),
        "mean_q_success": summarize(mean_q)["success_rate"], "mean_q": summarize(mean_q),
        "scenes_failed_by_k_networks": {k: failed_by.count(k) for k in range(n + 1)},
        "failures_in_scenes_most_fail": share_in_common(fails),
        "failures_in_scenes_most_fail_if_independent": independent,
    }
    common = fails.sum(0) > n / 2
    out["scene_failed_by"] = failed_by  # per scene, how many networks fail it: any other cross-tabulation
    out["scene_crashed_by"] = crashes.sum(0).tolist()  # and how many of those failures are collisions
    out["scenes_most_networks_fail"] = int(common.sum())
    out["planners"] = {path: {"success": float(s.float().mean()), "of_the_scenes_most_networks_fail_solves":
                              int((common & s).sum()), "fails": int((~s).sum()),
                              "of_those_most_networks_fail": int((common & ~s).sum())} for path, s in solved.items()}

    def collisions_by_place(scenes_: list[int]) -> dict[str, int]:  # where the ego was a decision before it collided
        hit = crashes[:, scenes_] == 1
        return {name: int((hit & (last_place[:, scenes_] == i)).sum()) for i, name in enumerate(PLACES)}

    out["collisions_by_last_place"] = collisions_by_place(list(range(args.episodes)))
    # the scenes most networks fail, by which planners solve them; and how the networks fail there
    groups: dict[tuple, list[int]] = {}
    for i in range(args.episodes):
        if common[i]:
            groups.setdefault(tuple(p for p, s in solved.items() if s[i]), []).append(i)
    out["scenes_most_networks_fail_by_planners_solving"] = [
        {"solved_by": list(k), "scenes": len(v), "network_failures": int(fails[:, v].sum()),
         "of_which_collisions": int(crashes[:, v].sum()), "collisions_by_last_place": collisions_by_place(v)}
        for k, v in sorted(groups.items())]
    Path(args.out).mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"{args.task}: networks {out['network_success_mean']:.3f} on average, "
          f"their mean Q {out['mean_q_success']:.3f}; failures in scenes most networks fail: "
          f"{out['failures_in_scenes_most_fail']:.2f} (independent: {independent:.2f}) -> {out_path}")


if __name__ == "__main__":
    main()
