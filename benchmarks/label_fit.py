r"""Is the planner's choice a function of the observation that another model class fits better than the network?

    python benchmarks/label_fit.py --states runs/imitation/left_observed_states.pt --task left --holdout 4 \
        --out results/ceiling/imitation/label_fit

`benchmarks/imitation.py` teaches the recipe's network the fair planner's actions (DAgger); on states it has not
trained on, the network reproduces fewer of them than repeat under a fresh draw of the planner's futures
(`--repeat`; figures in results/ceiling/imitation/README.md). Here gradient-boosted trees (LightGBM, multiclass, on the
flattened observation: every row's presence, position, velocity and the clock, as the network reads them) are
fitted to the same states and labels (all of a DAgger run's rounds but `--holdout`), scored on the held-out round's
states, and then drive the fixed batched evaluation scenes greedily, as `imitation.py --refit` does with a fresh
network. Trees split on single coordinates at any resolution, so where they fit the held-out labels much better
than the network, the observation carries the choice and the network is what misses it.

`--param KEY=VALUE` sets LightGBM's parameters (leaves, leaf size, regularisation, bagging). Writes
<out>/<task>.json: the states fitted and held out, the parameters, per number of boosting rounds the training and
held-out accuracy, and the last model's driving (success, collisions, time-outs). Needs LightGBM (`pip install -e
'.[bench]'`). `--summary` (no fit) gathers every fit under `--out`, the networks' of `imitation.py --refit --holdout
--out <out>/<arm>` too, into summary.md and fit.png: held-out accuracy against states fitted, per model.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path

import numpy as np
import torch
from _common import add_overwrite, compose_config, refuse_overwrite
from imitation import evaluate
from tensordict.nn import TensorDictModule

from trl_torchrl.apps import count_list, non_negative_int, positive_int
from trl_torchrl.config import env_overrides_from
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.evaluation import EVAL_SEED

PARAMS = {"num_leaves": 63, "learning_rate": 0.05, "min_data_in_leaf": 20}


def lightgbm_param(text: str) -> tuple[str, float | int | str]:
    """argparse type of --param: KEY=VALUE, the value a number where it reads as one."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"{text!r}: give KEY=VALUE, e.g. num_leaves=15")
    for kind in (int, float):
        try:
            return key, kind(value)
        except ValueError:
            pass
    return key, value


class TreePolicy(torch.nn.Module):
    """The booster's most probable action for each observation, as a TorchRL policy reads it."""

    def __init__(self, booster) -> None:
        super().__init__()
        self.booster = booster

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        flat = observation.reshape(-1, observation.shape[-2] * observation.shape[-1]).numpy()
        action = self.booster.predict(flat).argmax(-1)
        return torch.as_tensor(action, dtype=torch.long).reshape(observation.shape[:-2])


def fits(root: Path) -> list[dict]:
    """Every fit under `root` (<arm>/<task>.json: a network's from `imitation.py --refit --holdout`, trees' from
    this script), as rows: the arm, what it is, the states fitted, the held-out accuracy, the driving."""
    rows = []
    for path in sorted(root.glob("*/*.json")):
        d = json.loads(path.read_text())
        if "accuracy" in d:  # trees: the last boosting round's model is the one that drove
            model, held = f"trees {d['params']}", d["accuracy"][-1]["holdout_accuracy"]
            kind, reads = "trees", None
        elif "holdout_accuracy" in d:
            k = d["args"].get("members", 1)
            reads = d["args"].get("input", "observation")
            model = f"network {' '.join(d['set']) or '(default)'}, {d['args']['epochs']} epochs"
            model += "" if reads == "observation" else f", reads {reads} (not driven)"
            model += f", ensemble of {k}" if k > 1 else ""
            held = d["holdout_accuracy"]
            # the default network, one member, on the observation: the curve of held-out accuracy against the
            # states fitted (fit.png), whatever rounds it was fitted on
            kind = "default network" if not d["set"] and k == 1 and reads == "observation" else "network"
        else:
            continue
        rows.append({"arm": path.parent.name, "task": d["task"], "model": model, "states": d["states_total"],
                     "holdout_accuracy": held, "success": d.get("eval_success"), "collision": d.get("eval_collision"),
                     "kind": kind, "reads": reads, "leaves": d.get("params", {}).get("num_leaves")})
    return rows


def summarize_fits(root: Path, repeat: Path, overwrite: bool) -> None:
    """`--summary`: summary.md (a row per arm, held-out accuracy and driving per task) and fit.png (held-out
    accuracy against states fitted, with the share of the planner's labels that repeat, `imitation.py --repeat`)."""
    refuse_overwrite([root / "summary.md", root / "fit.png"], overwrite)
    rows = fits(root)
    if not rows:
        fail(f"no fits under {root}: run imitation.py --refit --holdout or label_fit.py --out there")
    tasks = [t for t in TASKS if any(r["task"] == t for r in rows)]
    ceiling = {t: json.loads((repeat / f"{t}_repeat.json").read_text())["agreement"] for t in tasks
               if (repeat / f"{t}_repeat.json").is_file()}
    cell = {(r["arm"], r["task"]): r for r in rows}
    head = " | ".join(f"{t}: states fitted, held out, success / collisions" for t in tasks)
    lines = [f"| arm | model | {head} |",
             "|---|---|" + "---|" * len(tasks)]
    for arm in dict.fromkeys(r["arm"] for r in rows):
        model = next(r["model"] for r in rows if r["arm"] == arm)
        lines.append(f"| {arm} | {model} | " + " | ".join(
            f"{c['states']}, **{c['holdout_accuracy']:.3f}**, " + (
                "not driven" if c["success"] is None else f"{c['success']:.3f} / {c['collision']:.3f}")
            if (c := cell.get((arm, t))) else "" for t in tasks) + " |")
    lines.append("")
    lines.append("Labels that repeat under a second draw of the planner's futures (`--repeat`): " + ", ".join(
        f"{t} {a:.3f}" for t, a in ceiling.items()))
    (root / "summary.md").write_text("\n".join(lines) + "\n")
    plot_fits(rows, tasks, ceiling, root / "fit.png")
    print("\n".join(lines))


def plot_fits(rows: list[dict], tasks: list[str], ceiling: dict[str, float], out: Path) -> None:
    """fit.png: per task, held-out accuracy against states fitted (log), on one y axis for every task. The default
    network's fits (one member, reading the observation) as a line over the states fitted; every other arm a marker
    of its own colour: triangles networks, diamonds networks given another input (scored, not driven), squares
    trees; the labels that repeat as a dashed line."""
    from matplotlib.figure import Figure

    on_curve = [r for r in rows if r["kind"] == "default network"]
    others = list(dict.fromkeys(r["arm"] for r in rows if r["kind"] != "default network"))
    palette = [f"C{i}" for i in range(10)] + ["olive", "navy", "teal", "maroon", "gold", "indigo"]
    color = {arm: palette[i % len(palette)] for i, arm in enumerate(others)}
    curve_arms = list(dict.fromkeys(r["arm"] for r in sorted(on_curve, key=lambda r: r["states"])))
    fig = Figure(figsize=(4.5 * len(tasks) + 3.2, 4.8), layout="constrained")
    axes = fig.subplots(1, len(tasks), sharey=True, squeeze=False)[0]
    handles: dict[str, object] = {}
    for ax, task in zip(axes, tasks):
        curve = sorted((r for r in on_curve if r["task"] == task), key=lambda r: r["states"])
        if curve:
            (line,) = ax.plot([r["states"] for r in curve], [r["holdout_accuracy"] for r in curve], "o-", color="k")
            handles.setdefault(f"network (default), fitted on the first rounds\n({', '.join(curve_arms)})", line)
        for r in rows:
            if r["task"] == task and r["kind"] != "default network":
                marker = "s" if r["kind"] == "trees" else "^" if r["reads"] == "observation" else "D"
                label = f"{r['arm']}: " + (f"trees, {r['leaves']} leaves" if r["kind"] == "trees" else re.sub(
                    r", \d+ epochs", "", r["model"]).replace("network (default), reads", "network reading"))
                (point,) = ax.plot(r["states"], r["holdout_accuracy"], marker, color=color[r["arm"]], ms=7,
                                   mec="k" if marker == "D" else None, mew=0.6)
                handles.setdefault(label, point)
        if task in ceiling:
            handles.setdefault("labels that repeat under a second\ndraw of the planner's futures (--repeat)",
                               ax.axhline(ceiling[task], ls="--", color="gray"))
        ax.set(xscale="log", xlabel="states fitted (log scale)", title=task)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("held-out accuracy (planner's labels)")
    fig.suptitle("Fitting the planner's labels: held-out accuracy against states fitted, per model")
    fig.legend(handles.values(), handles.keys(), fontsize=7, loc="outside right center")
    fig.savefig(out, dpi=120)


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--summary", action="store_true",
                        help="no fit: summary.md and fit.png of every fit under --out")
    parser.add_argument("--repeat", default="results/ceiling/imitation/repeat/observed",
                        help="with --summary: where imitation.py --repeat wrote <task>_repeat.json")
    parser.add_argument("--states", help="the states and labels imitation.py saved (--states)")
    parser.add_argument("--task", default="left", choices=list(TASKS), help="the task the states were gathered on")
    parser.add_argument("--holdout", type=non_negative_int, metavar="R", help="the round scored, left out of the fit")
    parser.add_argument("--rounds", type=count_list, default="100,300,1000",
                        help="boosting rounds at which accuracy is read")
    parser.add_argument("--param", nargs="*", default=[], metavar="KEY=VALUE", type=lightgbm_param,
                        help=f"LightGBM parameters over these: {PARAMS}, e.g. num_leaves=15 min_data_in_leaf=200")
    parser.add_argument("--eval-episodes", type=positive_int, default=300,
                        help="fixed batched evaluation scenes the last model drives")
    parser.add_argument("--out", default="results/ceiling/imitation/label_fit", help="where <task>.json goes")
    add_overwrite(parser)
    args = parser.parse_args()
    if args.summary:
        summarize_fits(Path(args.out), Path(args.repeat), args.overwrite)
        return
    if args.states is None or args.holdout is None:
        parser.error("give --states and --holdout (or --summary)")
    if not Path(args.states).is_file():
        parser.error(f"--states {args.states}: no such file: save one with imitation.py --states")
    checkpoints = sorted(set(args.rounds))  # the boosting rounds scored, in order
    out = Path(args.out) / f"{args.task}.json"
    refuse_overwrite([out], args.overwrite)
    try:
        import lightgbm as lgb
    except (ImportError, OSError) as err:  # OSError: the wheel's libgomp is missing
        fail(f"label_fit.py needs LightGBM ({err}): pip install -e '.[bench]'")
    data = torch.load(args.states)
    held = data["round"] == args.holdout
    if not held.any() or held.all():
        parser.error(f"--holdout {args.holdout}: {args.states} has rounds 0-{int(data['round'].max())}; hold out one "
                     "of them, not the only one")
    x = data["observation"].reshape(len(data["label"]), -1).numpy()
    y, h = data["label"].numpy(), held.numpy()
    cfg = compose_config(f"task={args.task}", "env.backend=batched")
    env = make_env(args.task, seed=EVAL_SEED, backend="batched", batch_size=args.eval_episodes,
                   **env_overrides_from(dict(cfg.env)))
    if env.observation_spec["observation"].shape[1:].numel() != x.shape[1]:
        parser.error(f"{args.states} holds observations of {x.shape[1]} numbers, the default env's have "
                     f"{env.observation_spec['observation'].shape[1:].numel()}: gather them with the default env")
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    params = {**PARAMS, **dict(args.param)}
    booster = lgb.train({"objective": "multiclass", "num_class": 3, "num_threads": 1, "seed": 0, "deterministic": True,
                         "verbose": -1, **params}, lgb.Dataset(x[~h], y[~h]), checkpoints[-1])
    fit_s = time.perf_counter() - t0
    accuracy = []
    for k in checkpoints:
        train = float(np.mean(booster.predict(x[~h], num_iteration=k).argmax(-1) == y[~h]))
        holdout = float(np.mean(booster.predict(x[h], num_iteration=k).argmax(-1) == y[h]))
        accuracy.append({"boosting_rounds": k, "train_accuracy": train, "holdout_accuracy": holdout})
        print(json.dumps(accuracy[-1]), flush=True)
    policy = TensorDictModule(TreePolicy(booster), in_keys=["observation"], out_keys=["action"])
    driving = evaluate(env, policy, args.eval_episodes)
    env.close()
    row = {"task": args.task, "states": str(args.states), "states_total": int((~h).sum()),
           "holdout_round": args.holdout, "holdout_states": int(h.sum()), "params": params,
           "accuracy": accuracy, **driving, "fit_s": round(fit_s, 1)}
    print(json.dumps({k: v for k, v in row.items() if k != "accuracy"}), flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(row, indent=1) + "\n")


if __name__ == "__main__":
    main()
