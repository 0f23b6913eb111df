r"""What does a network think waiting is worth near the time limit? Its Q-values against the returns it realises.

    python benchmarks/timeout_values.py --task left --episodes 200 --out results/ceiling/timeout_values/left.json \
        runs/ceiling/bootstrap_timeouts/left_dueling_scratch_seed?/checkpoints/last.pt

Every network plays the first `--episodes` fixed batched evaluation scenes greedily, each scene's first episode to
its end. Per decision it notes the Q-value of the action taken and the discounted return the episode then realised
from there (the network's own gamma; a time-out ends it, as the task does). Per network it writes:
- how much Q overestimates that return, over the decisions of episodes that succeed and of those that time out, and
  over the last three decisions of time-outs;
- `phantom`: at each time-out, max Q of the state the episode stops in, the value a TD target bootstrapped at the
  time limit adds (times gamma), and which no transition of training ever starts from;
- `clock_sweep`: in every state where the ego stands (speed below 0.5 m/s), the network's max Q and its share of
  decisions to wait (any action but the strongest acceleration), with the clock feature set to each value of
  `--clock`: whether the network sees waiting get worse as the time runs out.
Writes one JSON file, `--out`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from _common import add_overwrite, one_line_errors, refuse_overwrite
from tensordict import TensorDict
from torchrl.envs.utils import step_mdp

from trl_torchrl import checkpoint
from trl_torchrl.apps import positive_int
from trl_torchrl.envs import TASKS
from trl_torchrl.envs.paper import PAPER_CONFIG, features_range
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.evaluation import EVAL_SEED, checkpoint_policy

STANDING_MPS = 0.5


def clock_values(text: str) -> list[float]:
    """argparse type of --clock: comma-separated fractions of the episode left, each in [0, 1]."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--clock takes numbers in [0, 1] separated by commas, got {text!r}")
    if not all(0.0 <= v <= 1.0 for v in values):
        raise argparse.ArgumentTypeError(f"--clock values must lie in [0, 1], got {text!r}")
    return values


def play(policy, env, gamma: float) -> dict:
    """Each scene's first episode, greedily: per decision the chosen Q-value, the reward and the observation; per
    scene how it ended, and max Q of the observation it ended in."""
    n = env.batch_size.numel()
    env.set_seed(EVAL_SEED)
    td = env.reset()
    ended = torch.zeros(n, dtype=torch.bool)
    q_taken, rewards, alive, observations = [], [], [], []
    outcome = [""] * n
    phantom = torch.full((n,), float("nan"))
    with torch.no_grad():
        for _ in range(int(env.base_env.cfg.duration)):
            td = policy(td)
            observations.append(td["observation"].clone())
            q_taken.append(td["chosen_action_value"].view(-1).clone())
            alive.append(~ended)
            td = env.step(td)
            nxt = td["next"]
            rewards.append(nxt["reward"].view(-1).clone())
            done = nxt["done"].view(-1) & ~ended
            if done.any():
                final_q = policy(nxt.select("observation").clone())["action_value"].max(-1).values.view(-1)
                for b in done.nonzero().view(-1).tolist():
                    outcome[b] = ("success" if bool(nxt["success"].view(-1)[b]) else
                                  "collision" if bool(nxt["crashed"].view(-1)[b]) else "timeout")
                    phantom[b] = final_q[b]
            ended |= nxt["done"].view(-1)
            if ended.all():
                break
            td = step_mdp(td)
    q, r, live = torch.stack(q_taken, 1), torch.stack(rewards, 1), torch.stack(alive, 1)
    realised = torch.zeros_like(r)
    running = torch.zeros(n)
    for t in reversed(range(r.shape[1])):  # the return from each decision to the episode's end
        running = torch.where(live[:, t], r[:, t] + gamma * running, torch.zeros(n))
        realised[:, t] = running
    return {"q": q, "realised": realised, "alive": live, "outcome": outcome, "phantom": phantom,
            "observations": torch.stack(observations, 1)}


def ego_speed(observations: torch.Tensor) -> torch.Tensor:
    """The ego's speed [m/s] in each observation (its row's normalised vx, vy: [-1, 1] over the features' range)."""
    (_, _), (_, _), (vxl, vxh), (vyl, vyh) = features_range(PAPER_CONFIG["observation"]["features_range"])
    ego = observations[..., 0, :]
    return torch.hypot((ego[..., 3] + 1) / 2 * (vxh - vxl) + vxl, (ego[..., 4] + 1) / 2 * (vyh - vyl) + vyl)


def clock_sweep(policy, states: torch.Tensor, clocks: list[float]) -> list[dict]:
    """max Q and the share of waiting decisions over `states` [n, rows, features], with the clock set to each value
    (the ego row's last feature column, where `TimeLeft` puts it)."""
    rows = []
    with torch.no_grad():
        for c in clocks:
            obs = states.clone()
            obs[..., 0, -1] = c
            out = policy(td_of(obs))
            values, actions = out["action_value"], out["action"]
            rows.append({"clock": c, "states": int(obs.shape[0]),
                         "max_q": float(values.max(-1).values.mean()) if len(obs) else None,
                         "wait_share": float((actions != values.shape[-1] - 1).float().mean()) if len(obs) else None})
    return rows


def td_of(obs: torch.Tensor) -> TensorDict:
    """Observations as the batch a policy reads."""
    return TensorDict({"observation": obs}, batch_size=obs.shape[:1])


def mean(x: torch.Tensor) -> float | None:
    """The mean, None over no element."""
    return float(x.mean()) if x.numel() else None


def summarize(path: str, played: dict, sweep: list[dict]) -> dict:
    """One network's row: outcome rates, Q - realised return by outcome, phantom values and the clock sweep."""
    q, g, live, outcome = played["q"], played["realised"], played["alive"], played["outcome"]
    n = len(outcome)
    of = {k: torch.tensor([o == k for o in outcome]) for k in ("success", "collision", "timeout")}
    over = q - g
    steps = live.sum(1)
    last3 = live & (torch.arange(live.shape[1])[None] >= (steps[:, None] - 3))
    timeout = of["timeout"][:, None]
    return {"network": path, "episodes": n,
            **{f"{k}_rate": float(v.float().mean()) for k, v in of.items()},
            "overestimate_all": mean(over[live]),
            "overestimate_success": mean(over[live & of["success"][:, None]]),
            "overestimate_timeout": mean(over[live & timeout]),
            "overestimate_timeout_last3": mean(over[last3 & timeout]),
            "realised_timeout": mean(g[live & timeout]),
            "phantom": mean(played["phantom"][of["timeout"]]),
            "phantom_all_endings": mean(played["phantom"][~torch.isnan(played["phantom"])]),
            "clock_sweep": sweep}


COLLAPSED = 0.5  # a network that times out in at least half of the scenes has learned to wait out the clock


def read_output(path: str) -> dict:
    """One JSON file this script wrote; anything else stops with one line."""
    try:
        data = json.loads(Path(path).read_text())
        if isinstance(data.get("task"), str) and all("clock_sweep" in r for r in data["networks"]):
            return data
    except (ValueError, AttributeError, KeyError, TypeError):  # not JSON, not an object, no networks
        pass
    fail(f"{path} is no timeout_values.py output: give the JSON files it wrote")


def table(files: list[str]) -> str:
    """Markdown: per variant and task, the means over its networks, the networks that wait out the clock apart
    (the sweep's columns need its clocks 1, 0.2 and 0)."""
    head = ["variant", "task", "networks", "trained episodes", "success", "time-outs", "phantom: max Q at the time-out",
            "Q - realised, time-out episodes", "standing: max Q at clock 1 / 0.2 / 0", "Q at clock 0 above clock 1"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for f in files:
        data = read_output(f)
        waiting = [r["timeout_rate"] >= COLLAPSED for r in data["networks"]]
        for label, waits in (("waits out the clock", True), ("the others", False)):
            group = [r for r, w in zip(data["networks"], waiting) if w == waits]
            if not group:
                continue
            if len(group) == len(waiting):
                label = "all"  # no split: every network on one side

            def avg(values: list, fmt: str = ".2f") -> str:
                values = [v for v in values if v is not None]
                return f"{sum(values) / len(values):{fmt}}" if values else "-"

            sweeps = [{round(p["clock"], 3): p["max_q"] for p in r["clock_sweep"]} for r in group]
            clock = " / ".join(avg([sw.get(c) for sw in sweeps]) for c in (1.0, 0.2, 0.0))
            both = [sw for sw in sweeps if sw.get(0.0) is not None and sw.get(1.0) is not None]
            rising = str(sum(sw[0.0] > sw[1.0] for sw in both)) if both else "-"
            cells = [f"{Path(f).parent.name} ({label})", data["task"], str(len(group)),
                     avg([r["train_episodes"] for r in group], ".0f"),
                     *(avg([r[k] for r in group]) for k in ("success_rate", "timeout_rate", "phantom",
                                                             "overestimate_timeout")), clock, rising]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("inputs", nargs="+", help="checkpoints to play; with --table, this script's JSON outputs")
    parser.add_argument("--task", choices=list(TASKS), help="the task the checkpoints play (not with --table)")
    parser.add_argument("--episodes", type=positive_int, default=200)
    parser.add_argument("--clock", type=clock_values, default=[1.0, 0.5, 0.2, 1 / 15, 0.0],
                        help="clock values for the sweep, comma-separated fractions of the episode left (from 1)")
    parser.add_argument("--table", action="store_true", help="write the inputs' markdown table to --out instead")
    parser.add_argument("--out", required=True, help="the JSON file to write (with --table: the markdown file)")
    add_overwrite(parser)
    args = parser.parse_args()
    if not args.table and args.task is None:
        parser.error("give --task, the task the checkpoints play (or --table to tabulate JSON outputs)")
    missing = [f for f in args.inputs if not Path(f).is_file()]
    if missing:  # before the first network plays
        parser.error(f"no file {missing[0]}: give " + ("this script's JSON outputs" if args.table else
                                                       "checkpoints (runs/<run>/checkpoints/last.pt)"))
    refuse_overwrite([args.out], args.overwrite)
    if args.table:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(table(args.inputs))
        print(f"-> {args.out}")
        return
    torch.set_num_threads(1)
    rows = []
    for path in args.inputs:
        with one_line_errors():
            ckpt = checkpoint.load(path)
            cfg = ckpt["config"]
            env, policy, _ = checkpoint_policy(path, args.task, args.episodes, "batched")
        played = play(policy, env, float(cfg["algo"]["gamma"]))
        obs = played["observations"]
        standing = obs[played["alive"] & (ego_speed(obs) < STANDING_MPS)]
        sweep = clock_sweep(policy, standing, args.clock) if cfg["env"].get("time_feature") else []
        env.close()
        row = summarize(path, played, sweep) | {"train_episodes": ckpt.get("counters", {}).get("episodes"),
                                                "bootstrap_timeouts": cfg["algo"]["bootstrap_timeouts"],
                                                "time_feature": cfg["env"].get("time_feature")}
        rows.append(row)
        print(f"{path}: success {row['success_rate']:.3f} timeout {row['timeout_rate']:.3f} phantom "
              f"{row['phantom']} overestimate at time-outs {row['overestimate_timeout']}", flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"task": args.task, "episodes": args.episodes, "networks": rows},
                                         indent=1) + "\n")
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
