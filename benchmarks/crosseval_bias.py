r"""Why do the IV.A networks succeed less often in highway-env than on the batched backend? A shadow check.

    python benchmarks/crosseval_bias.py --runs runs/paper/paper_training --nets left_dueling:0 right_dqn:1 \
        --scenes 30 [--first-scene 0] [--batched-episodes 2000] --out shadow.json
    python benchmarks/crosseval_bias.py --analyze shadow*.json batched.json --out analysis.json   # + .png

Each network plays its greedy episodes in highway-env on the cross-evaluation's scenes (episodes 0..n-1 of the
evaluation stream, as `checkpoint_episodes` plays them). At every decision the highway-env scene is copied into
the batched simulator (`state_from_highway`) and stepped one decision with the action highway-env got. Compared:
- the observation of each decision (batched: of the copy at reset, else of the previous decision's copy after its
  step, both before removal and spawning as in highway-env; the clock feature appended the same way), and the
  network's greedy action on each backend's observation;
- the crash and arrival flags after each decision.
The first disagreement of each kind is kept with the scene, the decision and the rows / features that differ.
`--batched-episodes N` plays the network on batched scenes 0..N-1 of the evaluation stream (0..199: eval.json's).
`--analyze` pools the reports: success on the study's scene sets (highway 0..49, batched 0..199) and on fresh ones,
per network and averaged, with intervals that resample the scenes jointly over networks (every network plays the
same scenes) beside crosseval.csv's kind, which resamples networks only. The commands and numbers:
results/fidelity/crosseval_bias/README.md.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch
from _common import add_overwrite, one_line_errors, refuse_overwrite
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from trl_torchrl.apps import non_negative_int, positive_int
from trl_torchrl import checkpoint
from trl_torchrl.config import env_overrides_from
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.envs.batched.env import sim_config
from trl_torchrl.envs.batched.reference import state_from_highway
from trl_torchrl.envs.batched.sim import Simulator
from trl_torchrl.errors import ArgumentParser
from trl_torchrl.evaluation import EVAL_SEED, checkpoint_episodes
from trl_torchrl.report import stats
from trl_torchrl.transfer import load_expert

TOL = 1e-5  # float32 observations: equal up to rounding


def with_clock(obs: torch.Tensor, t: int, horizon: int, time_feature: bool) -> torch.Tensor:
    """The batched observation as `TimeLeft` extends it after t decisions."""
    obs = obs.float()
    if not time_feature:
        return obs
    col = torch.zeros_like(obs[..., :1])
    col[..., 0, 0] = max(0.0, min(1.0, 1.0 - t / horizon))
    return torch.cat([obs, col], -1)


def greedy(qnet, obs: torch.Tensor) -> tuple[int, torch.Tensor]:
    td = qnet(TensorDict({"observation": obs.unsqueeze(0)}, batch_size=[1]))
    q = td["action_value"][0]
    return int(q.argmax()), q


def describe(a: torch.Tensor, b: torch.Tensor) -> dict:
    diff = (a - b).abs()
    rows = sorted({int(r) for r in (diff > TOL).nonzero()[:, 0]})
    return {"max_abs": float(diff.max()), "rows": rows, "highway": a[rows].tolist(), "batched": b[rows].tolist()}


def shadow(path: Path, task: str, scenes: int, first: int = 0, verbose: bool = True) -> dict:
    """Highway-env episodes first..first+scenes-1 of the evaluation stream, each decision shadowed on a copy."""
    ckpt = checkpoint.load(path)
    env_cfg = ckpt["config"]["env"]
    overrides = env_overrides_from(env_cfg)
    time_feature = bool(overrides.pop("time_feature", False))
    env = make_env(task, seed=EVAL_SEED, action=env_cfg["action"], backend="highway", time_feature=time_feature,
                   **overrides)
    policy, _ = load_expert(path, env, env_cfg["action"], torch.device("cpu"))
    qnet = policy[0]
    scfg = sim_config(task, env_cfg["action"], **overrides)
    sim = Simulator(scfg, 1, dtype=torch.float64, kernel="numba")
    horizon = int(scfg.duration)
    env.set_seed(EVAL_SEED)
    env.base_env.episodes_started = first
    counts = {"decisions": 0, "obs_differ": 0, "action_differ": 0, "flags_differ": 0, "not_copied": 0}
    episodes, firsts = [], {}
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for k in range(first, first + scenes):
            td = env.reset()
            gym_env = env.base_env.gym_env
            ep = {"scene": k, "obs_differ": [], "action_differ": [], "flags_differ": []}
            # the batched observation of this decision: at reset, of the copied scene; after a step, the copy of the
            # previous decision's scene stepped once (highway-env observes before it removes and spawns vehicles,
            # so a copy taken after the step would see the new spawn: not what either backend's agent sees)
            st, _ = state_from_highway(gym_env, max_vehicles=scfg.max_vehicles)
            obs_bt = with_clock(sim.observe(st)["observation"][0], 0, horizon, time_feature)
            for t in range(horizon + 5):
                obs_hw = td["observation"]
                a_hw, q_hw = greedy(qnet, obs_hw)
                counts["decisions"] += 1
                if obs_bt is None:
                    counts["not_copied"] += 1
                else:
                    a_bt, q_bt = greedy(qnet, obs_bt)
                    if (obs_bt - obs_hw).abs().max() > TOL:
                        counts["obs_differ"] += 1
                        ep["obs_differ"].append(t)
                        firsts.setdefault("obs", {"scene": k, "decision": t, **describe(obs_hw, obs_bt)})
                    if a_bt != a_hw:
                        counts["action_differ"] += 1
                        ep["action_differ"].append(t)
                        firsts.setdefault("action", {"scene": k, "decision": t, "q_highway": q_hw.tolist(),
                                                     "q_batched": q_bt.tolist()})
                try:  # a scene of more vehicles than the batched slots is not shadowed at this decision
                    sim.state, _ = state_from_highway(gym_env, max_vehicles=scfg.max_vehicles)
                    out = sim.step(torch.tensor([a_hw]))
                except ValueError:
                    out = None
                td["action"] = torch.tensor(a_hw)
                td = env.step(td)
                nxt = td["next"]
                obs_bt = None if out is None else with_clock(out["observation"][0], t + 1, horizon, time_feature)
                if out is not None and any(bool(out[f][0]) != bool(nxt[f]) for f in ("crashed", "arrived")):
                    counts["flags_differ"] += 1
                    ep["flags_differ"].append(t)
                    firsts.setdefault("flags", {"scene": k, "decision": t, **{
                        f: [bool(nxt[f]), bool(out[f][0])] for f in ("crashed", "arrived")}})
                done = bool(nxt["done"])
                td = step_mdp(td)
                if done:
                    break
            ep.update(length=t + 1, crashed=int(nxt["crashed"]), arrived=int(nxt["arrived"]),
                      success=int(nxt["success"]))
            episodes.append(ep)
            if verbose:
                print(f"  scene {k}: len {ep['length']} crash {ep['crashed']} success {ep['success']} | obs differ at "
                      f"{ep['obs_differ']} action at {ep['action_differ']} flags at {ep['flags_differ']}", flush=True)
    env.close()
    return {"counts": counts, "first": firsts, "episodes": episodes,
            "highway_success": float(np.mean([e["success"] for e in episodes]))}


def batched_rates(path: Path, task: str, n: int, eval_scenes: int = 200) -> dict:
    """Success of the network on batched scenes 0..n-1 of the evaluation stream: the first `eval_scenes` are
    eval.json's (a scene's episode depends on its index only, not on the batch size), the rest are fresh."""
    eps = checkpoint_episodes(path, task, n, "batched")[0]
    success = np.array([e["success"] for e in eps], dtype=float)
    return {"scenes": n, "success": success.tolist(), "eval_scenes_success": float(success[:eval_scenes].mean()),
            "fresh_scenes_success": float(success[eval_scenes:].mean()), "all_success": float(success.mean())}


# -- analysis: the success gap on the cross-evaluation's scenes and on fresh ones, scenes resampled jointly ------
def _set_gap(hw: dict, bt: dict, hw_idx: np.ndarray, bt_idx: np.ndarray, rng: np.random.Generator) -> dict:
    """Mean over networks of highway success on scenes hw_idx minus batched success on scenes bt_idx, with the
    report's 95% interval that resamples each backend's scenes jointly over the networks, and the networks (the
    scene sets are common to all, so resampling networks alone, as crosseval.csv's interval did, leaves their
    shared luck out); and that networks-only interval beside it."""
    nets = sorted(set(hw) & set(bt))
    h = np.array([hw[n][hw_idx] for n in nets])  # [nets, scenes]
    b = np.array([bt[n][bt_idx] for n in nets])
    point, lo, hi = stats.scene_network_diff_ci([h], [b], seed=rng)
    d_net = h.mean(1) - b.mean(1)
    _, lo_n, hi_n = stats.bootstrap_ci(d_net, seed=rng)
    return {"nets": len(nets), "highway_scenes": int(h.shape[1]), "batched_scenes": int(b.shape[1]),
            "highway": float(h.mean()), "batched": float(b.mean()), "difference": point, "ci": [lo, hi],
            "ci_networks_only": [float(lo_n), float(hi_n)], "networks_negative": int((d_net < 0).sum())}


def _within(x: dict, idx_a: np.ndarray, idx_b: np.ndarray, rng: np.random.Generator) -> dict:
    """Mean over networks of success on scenes idx_a minus on scenes idx_b of the same backend, scenes resampled."""
    return _set_gap(x, x, idx_a, idx_b, rng)


def analyze(paths: list[str], runs: Path, eval_scenes: int, crosseval_scenes: int) -> dict:
    rng = np.random.default_rng(0)
    shadow_counts: dict[str, int] = {}
    hw: dict[str, dict[int, int]] = {}
    bt: dict[str, np.ndarray] = {}
    for path in paths:
        for net, r in json.loads(Path(path).read_text())["nets"].items():
            for k, v in r.get("counts", {}).items():
                shadow_counts[k] = shadow_counts.get(k, 0) + v
            for e in r.get("episodes", []):
                hw.setdefault(net, {})[e["scene"]] = e["success"]
            if "batched" in r:
                bt[net] = np.array(r["batched"]["success"])
    shadow_counts["episodes"] = sum(len(v) for v in hw.values())
    # highway: the scenes 0..n-1 every network played
    n_hw = min(max(v) + 1 for v in hw.values()) if hw else 0
    hw_arr = {net: np.array([v[k] for k in range(n_hw)]) for net, v in hw.items() if all(k in v for k in range(n_hw))}
    n_bt = min(len(v) for v in bt.values()) if bt else 0
    per_net = {}
    for net in sorted(set(hw_arr) | set(bt)):
        name, seed = net.split(":")
        run = runs / f"{name}_scratch_seed{seed}"
        row = {}
        for f, key in (("eval.json", "eval_json_batched"), ("eval_highway.json", "eval_highway_json")):
            if (run / f).exists():
                m = json.loads((run / f).read_text())
                row[key], row[key + "_episodes"] = m["success_rate"], m["episodes"]
        if net in hw_arr:
            row["highway_crosseval_scenes"] = float(hw_arr[net][:crosseval_scenes].mean())
            row["highway_fresh_scenes"] = float(hw_arr[net][crosseval_scenes:].mean())
        if net in bt:
            row["batched_eval_scenes"] = float(bt[net][:eval_scenes].mean())
            row["batched_fresh_scenes"] = float(bt[net][eval_scenes:n_bt].mean())
        per_net[net] = row
    a_hw, a_bt = np.arange(n_hw), np.arange(n_bt)
    cx_hw, fr_hw = a_hw[:crosseval_scenes], a_hw[crosseval_scenes:]
    ev_bt, fr_bt = a_bt[:eval_scenes], a_bt[eval_scenes:]
    out = {"shadow": shadow_counts, "highway_scenes": n_hw, "batched_scenes": n_bt, "per_net": per_net, "pooled": {}}
    pooled = out["pooled"]
    if hw_arr and bt:
        pooled["crosseval_sets: highway 0..%d - batched 0..%d" % (crosseval_scenes - 1, eval_scenes - 1)] = \
            _set_gap(hw_arr, bt, cx_hw, ev_bt, rng)
        pooled["fresh_sets: highway %d..%d - batched %d..%d" % (crosseval_scenes, n_hw - 1, eval_scenes, n_bt - 1)] = \
            _set_gap(hw_arr, bt, fr_hw, fr_bt, rng)
        pooled["all: highway 0..%d - batched 0..%d" % (n_hw - 1, n_bt - 1)] = _set_gap(hw_arr, bt, a_hw, a_bt, rng)
    if hw_arr:
        pooled["highway: crosseval scenes - fresh scenes"] = _within(hw_arr, cx_hw, fr_hw, rng)
    if bt:
        pooled["batched (all networks given): eval scenes - fresh scenes"] = _within(bt, ev_bt, fr_bt, rng)
    return out


def print_analysis(a: dict) -> None:
    print(f"shadow: {json.dumps(a['shadow'])}")
    keys = ("eval_json_batched", "batched_eval_scenes", "batched_fresh_scenes", "eval_highway_json",
            "highway_crosseval_scenes", "highway_fresh_scenes")
    print(f"{'net':22s} " + " ".join(f"{k[:22]:>22s}" for k in keys))
    for net, row in a["per_net"].items():
        print(f"{net:22s} " + " ".join(f"{row[k]:22.3f}" if k in row else f"{'':22s}" for k in keys))
    for name, g in a["pooled"].items():
        print(f"{name}: {g['difference']:+.3f} [{g['ci'][0]:+.3f}, {g['ci'][1]:+.3f}] (networks-only interval "
              f"[{g['ci_networks_only'][0]:+.3f}, {g['ci_networks_only'][1]:+.3f}], {g['networks_negative']} of "
              f"{g['nets']} networks negative; {g['highway_scenes']} vs {g['batched_scenes']} scenes; "
              f"{g['highway']:.3f} vs {g['batched']:.3f})")


def plot(a: dict, out: Path) -> None:
    """analysis.png: each pooled difference (mean over networks) with its 95% interval, scenes resampled jointly
    over the networks; 0 and the +-0.03 target (README.md beside it) marked."""
    from matplotlib.figure import Figure

    names = list(a["pooled"])
    fig = Figure(figsize=(10.5, 0.5 * len(names) + 2.6), layout="constrained")
    ax = fig.subplots()
    for y, name in enumerate(names):
        g = a["pooled"][name]
        ax.plot(g["ci"], [y, y], color="tab:blue", lw=2, label="95% interval (scenes and networks resampled)")
        ax.plot(g["difference"], y, "o", color="tab:blue", label="difference, mean over networks")
    ax.axvline(0, color="grey", lw=1, label="no difference")
    target = "\u00b10.03: the target (|highway - batched| <= 0.03 would show the backends agree)"
    for x in (-0.03, 0.03):
        ax.axvline(x, color="tab:red", lw=0.8, ls=":", label=target)
    ax.set_yticks(range(len(names)), [f"{n} ({a['pooled'][n]['nets']} networks)" for n in names], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("success-rate difference (95% interval, scenes resampled jointly over networks)")
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    fig.legend(unique.values(), unique.keys(), fontsize=8, loc="outside lower center", ncols=2, frameon=False)
    fig.suptitle("IV.A networks: success-rate differences, highway-env - batched and between scene sets of one "
                 "backend", fontsize=10)
    fig.savefig(out, dpi=110)


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", default="runs/paper/paper_training", help="the IV.A runs (read only)")
    parser.add_argument("--nets", nargs="+", default=["left_dueling:0"], help="task_algo:seed of each network")
    parser.add_argument("--scenes", type=non_negative_int, default=30, help="highway-env scenes per network (0: none)")
    parser.add_argument("--first-scene", type=non_negative_int, default=0, help="first highway-env scene of the stream")
    parser.add_argument("--batched-episodes", type=non_negative_int, default=0,
                        help="also the batched evaluation, this many")
    parser.add_argument("--analyze", nargs="+", default=[], help="combine these reports into the analysis")
    parser.add_argument("--eval-scenes", type=positive_int, default=200, help="batched scenes of eval.json")
    parser.add_argument("--crosseval-scenes", type=positive_int, default=50,
                        help="highway-env scenes of eval_highway.json")
    parser.add_argument("--out", default="", help="write the report as JSON here (--analyze: and its .png)")
    add_overwrite(parser)
    args = parser.parse_args()
    out = Path(args.out)
    refuse_overwrite([out, *([out.with_suffix(".png")] if args.analyze else [])] if args.out else [], args.overwrite)
    if args.analyze:
        a = analyze(args.analyze, Path(args.runs), args.eval_scenes, args.crosseval_scenes)
        print_analysis(a)
        if args.out:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(a, indent=1))
            plot(a, out.with_suffix(".png"))
        return
    paths = {}
    for net in args.nets:
        name, sep, seed = net.partition(":")
        if not (sep and seed.isdigit() and name.split("_")[0] in TASKS):
            parser.error(f"--nets {net}: give task_algo:seed, e.g. left_dueling:0")
        paths[net] = Path(args.runs) / f"{name}_scratch_seed{seed}" / "checkpoints" / "last.pt"
    with one_line_errors():  # every network, before the first one's long shadow
        for path in paths.values():
            checkpoint.load(path)
    torch.set_num_threads(1)
    report = {"settings": vars(args), "nets": {}}
    for net, path in paths.items():
        task = net.split("_")[0]
        t0 = time.perf_counter()
        print(f"{net}: {path}", flush=True)
        r = shadow(path, task, args.scenes, args.first_scene) if args.scenes else {}
        if args.batched_episodes:
            r["batched"] = batched_rates(path, task, args.batched_episodes)
        r["seconds"] = time.perf_counter() - t0
        report["nets"][net] = r
        if args.scenes:
            print(f"{net}: {json.dumps(r['counts'])}; highway success {r['highway_success']:.3f}", flush=True)
            print(f"  first: {json.dumps(r['first'])}", flush=True)
        if args.batched_episodes:
            b = r["batched"]
            print(f"{net}: batched success, eval scenes {b['eval_scenes_success']:.3f}, fresh "
                  f"{b['fresh_scenes_success']:.3f}, all {b['all_success']:.3f} of {b['scenes']}", flush=True)
        if args.out:  # after every network: a long run stopped early keeps the networks it finished
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
