"""Fidelity of the batched backend to highway-env, at two levels.

    python benchmarks/fidelity.py [--scenes 20] [--highway-episodes 200] [--batched-episodes 1000] [--out f.json]
        [--kernel auto|numba|torch] [--version v0|v2]
        [--policies brake,accelerate,random,agent --agent 'runs/G/{task}_dueling_scratch_seed0/checkpoints/last.pt']
    python benchmarks/fidelity.py --merge a.json b.json ... --out all.json    # cells run as separate jobs

Step level: a highway-env scene (spawning off) is copied into the batched simulator at reset, then both run on
their own with the same actions, for 1 s (one decision) and for the whole episode; errors in position (m), speed
(m/s) and heading (rad) over every vehicle still on the road, in float64 (the default state with the numba
kernel) and in float32 (the torch kernel's), and the share of scenes whose episode ends the same way (crash,
arrival or time-out, at the same decision). `--policies ""` runs the step level only.

Distribution level: always brake, always accelerate and uniformly random policies, per task: collision rate,
arrival rate (at the task's exit), episode length (decisions) and mean ego speed (m/s), with 95% bootstrap
intervals for each backend and for the difference (batched - highway). highway-env scenes are episodes of stream
S (`episode_seed(S, k)`, `--stream S`, default 0); batched scenes are the first episodes of scenes 0..n-1 of stream
S. The two backends draw their scenes from the same distributions but with different random generators, so only
distributions compare.
The `agent` policy is a trained network acting greedily (`--agent`, a checkpoint path with `{task}` in it), run
through `make_env` with its checkpoint's env settings on the evaluation stream of both backends. `pooled` is each
metric's difference averaged over the cells, for small biases that no single cell resolves.
`--version` picks highway-env's intersection for both backends (v0, the paper's, by default; v2: front vehicles
also on connected lanes); the agent is played in its checkpoint's own version.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
import torch
from _common import add_overwrite, refuse_overwrite, task_list
from matplotlib.figure import Figure

from trl_torchrl.apps import existing_file, non_negative_int, positive_int
from trl_torchrl.envs import KERNELS, TASKS, episode_seed
from trl_torchrl.envs.batched import geometry as geo
from trl_torchrl.envs.batched.env import BatchedIntersectionEnv
from trl_torchrl.envs.batched.reference import state_from_highway
from trl_torchrl.envs.batched.sim import SimConfig, Simulator
from trl_torchrl.envs.highway import TaskIntersectionEnv
from trl_torchrl.envs.intersection import highway_config
from trl_torchrl.envs.paper import VERSIONS
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.evaluation import checkpoint_episodes, episode_metrics
from trl_torchrl.report import stats

POLICIES = ("brake", "accelerate", "random", "agent")
METRICS = ("crashed", "arrived", "length", "speed")  # compared per cell, from each backend's episode records
RESAMPLES = 2000  # bootstrap draws per interval


def policy_actions(policy: str, n: int, rng: np.random.Generator) -> np.ndarray:
    if policy == "brake":
        return np.zeros(n, dtype=np.int64)
    if policy == "accelerate":
        return np.full(n, 2, dtype=np.int64)
    return rng.integers(0, 3, size=n)


# -- step level ------------------------------------------------------------------------------------------------
def errors(st, vehicles, on_road) -> tuple[float, float, float]:
    pos = spd = hed = 0.0
    for n, v in enumerate(vehicles):
        if v in on_road:
            pos = max(pos, float(np.hypot(float(st.x[0, n]) - v.position[0], float(st.y[0, n]) - v.position[1])))
            spd = max(spd, abs(float(st.speed[0, n]) - v.speed))
            hed = max(hed, abs(float(geo.wrap_to_pi(st.heading[0, n].double() - v.heading))))
    return pos, spd, hed


def step_level(task: str, scenes: int, dtype: torch.dtype, kernel: str = "auto", version: str = "v0") -> dict:
    """Errors after 1 s and over the episode (until highway-env's episode ends), and the share of scenes whose
    episode ends the same way (crashed, arrived, length) on both backends."""
    one, whole, same = [], [], []
    for seed in range(scenes):
        env = TaskIntersectionEnv(config=highway_config(task, spawn_probability=0.0, version=version))
        env.reset(seed=episode_seed(0, seed))
        sim = Simulator(SimConfig(task=task, spawn_probability=0.0, version=version), 1, dtype=dtype, kernel=kernel)
        st, vehicles = state_from_highway(env, dtype=dtype)
        sim.state = st
        actions = np.random.default_rng(seed).integers(0, 3, size=15)
        worst = (0.0, 0.0, 0.0)
        ends: dict[str, tuple] = {}
        for t, a in enumerate(actions):  # both run to their own episode's end; errors while highway-env runs
            out = sim.step(torch.tensor([int(a)]))
            if "highway" not in ends:
                _, _, terminated, truncated, info = env.step(int(a))
                err = errors(sim.state, vehicles, env.road.vehicles)
                if t == 0:
                    one.append(err)
                worst = tuple(max(w, e) for w, e in zip(worst, err))
                if terminated or truncated:
                    ends["highway"] = (bool(info["crashed"]), bool(info["arrived"]), t + 1)
            if "batched" not in ends and bool(out["terminated"][0] | out["truncated"][0]):
                ends["batched"] = (bool(out["crashed"][0]), bool(out["arrived"][0]), t + 1)
            if len(ends) == 2:
                break
        whole.append(worst)
        same.append(ends["highway"] == ends["batched"])
    one_a, whole_a = np.array(one), np.array(whole)
    report = {f"{span}_{what}_{stat}": float(fn(arr[:, k]))
              for span, arr in (("1s", one_a), ("episode", whole_a))
              for k, what in enumerate(("position_m", "speed_mps", "heading_rad"))
              for stat, fn in (("max", np.max), ("median", np.median))}
    report["same_outcome"] = float(np.mean(same))
    report["scenes"] = scenes
    return report


# -- distribution level -------------------------------------------------------------------------------------------
def action_rng(stream: int) -> np.random.Generator:
    """The random policy's draws; stream 0 keeps the draws of the committed results."""
    return np.random.default_rng((1, stream) if stream else 1)


def columns(episodes: list[dict[str, float]]) -> dict[str, np.ndarray]:
    """The compared metrics of episode records (`episode_metrics`), one array each."""
    return {k: np.array([e[k] for e in episodes], dtype=float) for k in METRICS}


def highway_episodes(task: str, policy: str, n: int, stream: int = 0, version: str = "v0") -> dict[str, np.ndarray]:
    env = TaskIntersectionEnv(config=highway_config(task, version=version))
    rng = action_rng(stream)
    episodes = []
    for k in range(n):
        env.reset(seed=episode_seed(stream, k))
        rewards, speeds = [], []
        for a in policy_actions(policy, 100, rng):
            _, reward, terminated, truncated, info = env.step(int(a))
            rewards.append(reward)
            speeds.append(info["speed"])
            if terminated or truncated:
                break
        episodes.append(episode_metrics(total_reward=sum(rewards), length=len(speeds), mean_speed=np.mean(speeds),
                                        distance=info["distance"], crashed=info["crashed"], arrived=info["arrived"]))
    return columns(episodes)


def batched_episodes(task: str, policy: str, n: int, kernel: str = "auto", stream: int = 0,
                     version: str = "v0") -> tuple[dict[str, np.ndarray], int]:
    """The first episode of each of n scenes (no length bias from a fixed time window); and the arrivals skipped
    because a scene's slots were full (`Simulator.spawn_overflows`: highway-env has no limit, so any is a
    difference)."""
    env = BatchedIntersectionEnv(task, batch_size=n, seed=stream, kernel=kernel, version=version)
    sim = env.sim
    scenes = torch.arange(n)
    sim.reset(scenes, env.scene_keys(scenes))
    rng = action_rng(stream)
    done = torch.zeros(n, dtype=torch.bool)
    res = {k: torch.zeros(n) for k in ("return", "crashed", "arrived", "success", "distance", "length", "speed")}
    speed_sum, reward_sum = torch.zeros(n), torch.zeros(n)
    for t in range(int(sim.cfg.duration)):
        out = sim.step(torch.as_tensor(policy_actions(policy, n, rng)))
        speed_sum += torch.where(done, 0.0, out["speed"].float())
        reward_sum += torch.where(done, 0.0, out["reward"].float())
        ends = (out["terminated"] | out["truncated"]) & ~done
        for key in ("crashed", "arrived", "success", "distance"):
            res[key][ends] = out[key][ends].float()
        res["return"][ends] = reward_sum[ends]
        res["length"][ends] = t + 1
        res["speed"][ends] = speed_sum[ends] / (t + 1)
        done |= ends
        if bool(done.all()):
            break
    return columns([episode_metrics(total_reward=res["return"][b], length=res["length"][b],
                                    mean_speed=res["speed"][b], distance=res["distance"][b],
                                    crashed=res["crashed"][b], arrived=res["arrived"][b], success=res["success"][b])
                    for b in range(n)]), sim.spawn_overflows


def agent_episodes(path: str, task: str, backend: str, n: int, kernel: str = "auto") -> dict[str, np.ndarray]:
    """Greedy episodes of the checkpoint's network on `backend` (batched: with frame `kernel`), with the env settings
    it was trained with."""
    eps, _ = checkpoint_episodes(path, task, n, backend, kernel=kernel)
    return columns(eps)


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=task_list, default=list(TASKS))
    parser.add_argument("--scenes", type=non_negative_int, default=20, help="step-level scenes per task (0: skip)")
    parser.add_argument("--highway-episodes", type=positive_int, default=200, help="per task and policy")
    parser.add_argument("--batched-episodes", type=positive_int, default=1000, help="per task and policy")
    parser.add_argument("--policies", default="brake,accelerate,random",
                        help=f"comma-separated, of {', '.join(POLICIES)} (agent needs --agent; '' for none)")
    parser.add_argument("--stream", type=non_negative_int, default=0,
                        help="seed stream of the fixed-policy episodes (another stream: an independent replication)")
    parser.add_argument("--kernel", default="auto", choices=KERNELS, help="the batched backend's frame kernel")
    parser.add_argument("--version", default="v0", choices=tuple(VERSIONS),
                        help="highway-env's intersection, in both backends (the agent plays its checkpoint's)")
    parser.add_argument("--agent", default="", help="checkpoint of the agent policy, '{task}' filled in per task")
    parser.add_argument("--merge", nargs="+", type=existing_file, default=[],
                        help="combine these reports (of separate jobs) into --out")
    parser.add_argument("--out", default="", help="write the numbers as JSON here (+ .csv, _differences.png)")
    add_overwrite(parser)
    args = parser.parse_args()
    if args.merge:
        report = merge([json.loads(Path(p).read_text()) for p in args.merge])
        refuse_overwrite(report_files(Path(args.out), bool(report["distribution"])) if args.out else [],
                         args.overwrite)
        report["pooled"] = pooled(report)
        print_agreement(report)
        if args.out:
            write_report(report, Path(args.out))
        return
    policies = [p for p in args.policies.split(",") if p]  # --policies "": the step level only
    if policies and min(args.highway_episodes, args.batched_episodes) < 2:
        parser.error("--highway-episodes and --batched-episodes must be at least 2: a difference's interval needs "
                     "two episodes a side")
    unknown = sorted(set(policies) - set(POLICIES))
    if unknown:
        parser.error(f"unknown policies {unknown}: choose from {', '.join(POLICIES)}")
    if "agent" in policies and "{task}" not in args.agent:
        parser.error("the agent policy needs --agent PATH with {task} in it, e.g. "
                     "runs/G/{task}_dueling_scratch_seed0/checkpoints/last.pt")
    missing = [args.agent.format(task=t) for t in args.tasks if "agent" in policies
               and not Path(args.agent.format(task=t)).is_file()]
    if missing:  # before the step level and the other policies' episodes
        parser.error(f"--agent: no checkpoint at {missing[0]}: check the path, or train one first")
    refuse_overwrite(report_files(Path(args.out), bool(policies)) if args.out else [], args.overwrite)
    torch.set_num_threads(1)
    tasks = args.tasks
    report: dict = {"step_level": {}, "distribution": {}, "settings": vars(args)}

    for task in tasks if args.scenes else []:
        for name, dtype in (("float64", torch.float64), ("float32", torch.float32)):
            r = step_level(task, args.scenes, dtype, args.kernel, args.version)
            report["step_level"][f"{task}/{name}"] = r
            print(f"step {task:8s} {name}: 1 s max pos {r['1s_position_m_max']:.2e} m, speed "
                  f"{r['1s_speed_mps_max']:.2e} m/s, heading {r['1s_heading_rad_max']:.2e} rad | episode max pos "
                  f"{r['episode_position_m_max']:.2e} (median {r['episode_position_m_median']:.2e}) m, speed "
                  f"{r['episode_speed_mps_max']:.2e} m/s, heading {r['episode_heading_rad_max']:.2e} rad | same "
                  f"outcome in {r['same_outcome']:.1%} of {r['scenes']} scenes", flush=True)

    rng = np.random.default_rng(0)
    for task in tasks:
        for policy in policies:
            agent = args.agent.format(task=task)
            t0 = time.perf_counter()
            hw = (agent_episodes(agent, task, "highway", args.highway_episodes) if policy == "agent"
                  else highway_episodes(task, policy, args.highway_episodes, args.stream, args.version))
            t_hw = time.perf_counter() - t0
            t0 = time.perf_counter()
            if policy == "agent":
                bt, skipped = agent_episodes(agent, task, "batched", args.batched_episodes, args.kernel), None
            else:
                bt, skipped = batched_episodes(task, policy, args.batched_episodes, args.kernel, args.stream,
                                               args.version)
            t_bt = time.perf_counter() - t0
            cell = {"highway_seconds": t_hw, "batched_seconds": t_bt,
                    **({} if skipped is None else {"batched_spawns_skipped": skipped})}
            line = []
            for metric in METRICS:
                # one generator across all intervals, drawn in this order: the committed results' draws
                _, lo_h, hi_h = stats.bootstrap_ci(hw[metric], RESAMPLES, seed=rng)
                _, lo_b, hi_b = stats.bootstrap_ci(bt[metric], RESAMPLES, seed=rng)
                _, lo_d, hi_d = stats.diff_ci(bt[metric], hw[metric], RESAMPLES, seed=rng)
                d = float(bt[metric].mean() - hw[metric].mean())
                agree = lo_d - 1e-6 <= 0 <= hi_d + 1e-6  # float32 vs float64 rounding on constant metrics
                cell[metric] = {"highway": float(hw[metric].mean()), "highway_ci": [lo_h, hi_h],
                                "batched": float(bt[metric].mean()), "batched_ci": [lo_b, hi_b],
                                "difference": d, "difference_ci": [lo_d, hi_d], "agree": bool(agree)}
                line.append(f"{metric} {hw[metric].mean():.3f} [{lo_h:.3f},{hi_h:.3f}] vs {bt[metric].mean():.3f} "
                            f"[{lo_b:.3f},{hi_b:.3f}] diff {d:+.3f} [{lo_d:+.3f},{hi_d:+.3f}]"
                            f"{'' if agree else ' *'}")
            report["distribution"][f"{task}/{policy}"] = cell
            skips = "" if skipped is None else f", {skipped} spawns skipped"
            print(f"dist {task:8s} {policy:10s} (highway {len(hw['crashed'])} eps {t_hw:.0f} s, batched "
                  f"{len(bt['crashed'])} eps {t_bt:.1f} s{skips}): " + "; ".join(line), flush=True)
    report["pooled"] = pooled(report)
    print_agreement(report)
    if args.out:
        write_report(report, Path(args.out))


def report_files(out: Path, distribution: bool) -> list[Path]:
    """What write_report writes: the JSON, and with distribution cells its table and plot."""
    return [out, *([out.with_suffix(".csv"), out.with_name(out.stem + "_differences.png")] if distribution else [])]


def write_report(report: dict, out: Path) -> None:
    """<out> (JSON), and beside it, when there are distribution cells, a table (.csv) and a plot of the differences
    with their 95% intervals (_differences.png)."""
    _, table, plot = report_files(out, True)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    cells = report["distribution"]
    if not cells:
        return
    rows = [{"cell": name, "metric": metric, "highway": m["highway"], "batched": m["batched"],
             "difference": m["difference"], "ci_low": m["difference_ci"][0], "ci_high": m["difference_ci"][1],
             "agree": m["agree"]}
            for name, c in cells.items() for metric, m in c.items() if isinstance(m, dict)]
    with table.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    units = {"crashed": "crash rate", "arrived": "arrival rate", "length": "episode length (decisions)",
             "speed": "ego speed (m/s)"}
    names = list(cells)
    fig = Figure(figsize=(13, 0.45 * len(names) + 1.6), layout="constrained")
    axes = fig.subplots(1, len(METRICS), sharey=True)
    for ax, metric in zip(axes, METRICS):
        for y, name in enumerate(names):
            m = cells[name][metric]
            lo, hi = m["difference_ci"]
            color = "tab:blue" if m["agree"] else "tab:red"
            ax.plot([lo, hi], [y, y], color=color, lw=2)
            ax.plot(m["difference"], y, "o", color=color)
        ax.axvline(0, color="grey", lw=1)
        ax.set_title(units[metric], fontsize=10)
        ax.set_xlabel("batched - highway-env")
    axes[0].set_yticks(range(len(names)), names)
    axes[0].invert_yaxis()  # shared: the first cell on top
    fig.suptitle("Batched backend vs highway-env: differences with 95% bootstrap intervals (red: 0 outside)")
    fig.savefig(plot, dpi=110)


def merge(reports: list[dict]) -> dict:
    """One report from several jobs' (each a subset of tasks and policies); a cell in two reports is an error."""
    out: dict = {"step_level": {}, "distribution": {}, "settings": [r["settings"] for r in reports]}
    for r in reports:
        for level in ("step_level", "distribution"):
            twice = set(out[level]) & set(r[level])
            if twice:
                fail(f"cells {sorted(twice)} are in more than one report: merge each job once")
            out[level].update(r[level])
    return out


def print_agreement(report: dict) -> None:
    agree = [m["agree"] for c in report["distribution"].values() for k, m in c.items() if isinstance(m, dict)]
    print(f"distribution: {sum(agree)}/{len(agree)} metric cells with 0 inside the 95% CI of the difference "
          "(* marks the others)")
    for metric, p in report["pooled"].items():
        print(f"pooled over {p['cells']} cells: {metric} difference {p['difference']:+.4f} "
              f"[{p['difference_ci'][0]:+.4f}, {p['difference_ci'][1]:+.4f}]")


def pooled(report: dict) -> dict:
    """Per metric, the mean over cells of the difference, with a normal-approximation 95% interval from each cell's
    bootstrap interval (half-width / 1.96 as its standard error); cells with a zero-width interval (always brake:
    no variance) are left out. A small bias that no single cell resolves shows up here."""
    out = {}
    for metric in METRICS:
        cells = [c[metric] for c in report["distribution"].values()
                 if c[metric]["difference_ci"][1] > c[metric]["difference_ci"][0]]
        if not cells:
            continue
        d = float(np.mean([m["difference"] for m in cells]))
        se = float(np.sqrt(sum(((m["difference_ci"][1] - m["difference_ci"][0]) / 3.92) ** 2 for m in cells))
                   / len(cells))
        out[metric] = {"cells": len(cells), "difference": d, "difference_ci": [d - 1.96 * se, d + 1.96 * se]}
    return out


if __name__ == "__main__":
    main()
