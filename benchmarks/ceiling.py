"""How close to the planner can a DQN-family recipe drive? Recipe variants against the default, task by task.

    python benchmarks/ceiling.py --root runs/ceiling [--baseline default] [--out results/ceiling]
    python benchmarks/ceiling.py --summary results/ceiling/highway/*/evaluation.json [--out results/ceiling]
    python benchmarks/ceiling.py --compare <variant's evaluation.json ...> --against <baseline's ...> --out DIR
    python benchmarks/ceiling.py --compare <evaluation.json ...> --planner <oracle.py's <task>_scenes.json ...>
        --out DIR

Reads the finished runs under <root>/<variant>/ (any depth below it; a symlink to another study's runs counts),
one variant per directory, each trained as the default recipe with a few settings changed:
    python -m trl_torchrl.train task=left 'train.seeds=[0,1,2,3,4]' runs_dir=runs/ceiling/<variant> <settings>
What each variant changed is read off its runs' configs (the settings that differ from the baseline's), not from
its name. Per variant and task: the final greedy success of each seed (eval.json, the same fixed scenes for every
run), its mean and IQM with 95% bootstrap intervals over seeds, and the difference of the means to the baseline
with its interval (the two groups resampled apart); and for a variant run on every task of the baseline, an
`all` row: the mean over tasks of those differences, seeds resampled within each task and group. Writes
<out>/variants.json and variants.md.

--summary reads `python -m trl_torchrl.evaluate` results (evaluation.json; highway-env, fixed scenes) of one
recipe's networks, one cell per network and task, and writes <out>/summary.json: per task the IQM of the seeds'
success with its stratified bootstrap interval, the seeds, the scenes per network and the training budget (read off
each network's run); and the lowest seed's network of each task, trimmed to what `evaluate` needs (under 1 MB), into
<out>/checkpoints/ with its evaluation as <task>_seed<n>.eval.json.

--compare / --against read the same kind of tables for two recipes (each network once, by its checkpoint) and write
<out>/compare.json: per task both recipes' mean success over networks and the difference with its interval (the two
groups resampled apart), and over the tasks both have, the mean of those differences (seeds resampled within each
task and group): the statistic of the rule for a new default (results/ceiling/runs/README.md). With --planner instead of
--against, the baseline is `benchmarks/oracle.py`'s planner, scene by scene (its <task>_scenes.json, task read off
the name): its success rate, resampled over scenes, in place of the baseline networks' mean.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from _common import add_overwrite, refuse_overwrite
from omegaconf import OmegaConf

from trl_torchrl import checkpoint
from trl_torchrl.config import BATCHED_SCENES, Config
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.report import stats
from trl_torchrl.runs import finished_runs, read_eval
from trl_torchrl.zoo import KEPT

# Settings that say how a run was driven or logged, not what it learned with.
IGNORED = ("seed", "runs_dir", "run_name", "device", "train.seeds", "train.eval_every", "train.eval_episodes",
           "train.progress", "train.final_eval_workers", "train.checkpoint_every", "train.resume", "train.video_every",
           "experiment.", "logger.", "transfer.experts_dir", "task.")


def flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def changed(config: dict[str, Any], baseline: dict[str, Any]) -> dict[str, Any]:
    """The settings of `config` that differ from `baseline`'s, as key=value; a setting that one of them predates
    counts as its schema default."""
    defaults = flat(OmegaConf.to_container(OmegaConf.structured(Config)))
    a, b = {**defaults, **flat(config)}, {**defaults, **flat(baseline)}
    for d in (a, b):  # an unset batch is the batched backend's default batch
        d["env.batch_size"] = d["env.batch_size"] or BATCHED_SCENES
    keys = sorted(k for k in a.keys() | b.keys() if not any(k == i or k.startswith(i) for i in IGNORED if i))
    return {k: a.get(k) for k in keys if a.get(k) != b.get(k)}


def variants(root: Path) -> dict[str, dict[str, list[tuple[int, Path, dict]]]]:
    """variant -> task -> [(seed, run dir, run.json)], seeds in order."""
    out: dict[str, dict[str, list]] = {}
    for vdir in sorted(p for p in root.iterdir() if p.is_dir()):
        for run_dir, meta in finished_runs(vdir):
            if meta["transfer"]["source"]:
                continue
            out.setdefault(vdir.name, {}).setdefault(meta["task"], []).append((meta["seed"], run_dir, meta))
    for tasks in out.values():
        for runs in tasks.values():
            runs.sort(key=lambda r: r[0])
    return out


def own_task_rows(tables: list[Path]):
    """The rows of evaluate's evaluation.json tables, each a network on the task it was trained on."""
    for table in tables:
        for row in json.loads(table.read_text()):
            if row["task"] != row["trained_on"]:
                fail(f"{table} evaluates a {row['trained_on']} network on {row['task']}: "
                     "evaluate each network on its own task")
            yield row


def summary(tables: list[Path], out: Path, overwrite: bool) -> None:
    """summary.json from evaluation tables: task -> IQM of the seeds' success [95% CI], seeds, scenes, budget."""
    per_task: dict[str, list[dict[str, Any]]] = {}
    rows = list(own_task_rows(tables))
    needed = [p for row in rows for p in (Path(row["checkpoint"]), Path(row["checkpoint"]).parents[1] / "run.json")]
    missing = [str(p) for p in needed if not p.is_file()]
    if missing:  # the evaluation names its runs' checkpoints, which are not committed
        fail(f"{missing[0]} is missing ({len(missing)} files in all): --summary reads the run.json and checkpoint of "
             "each network the evaluation names: train them first (the screen command), and run from where it ran")
    for row in rows:
        run = json.loads((Path(row["checkpoint"]).parents[1] / "run.json").read_text())
        per_task.setdefault(row["task"], []).append({"seed": run["seed"], "success": row["success_rate"],
                                                     "scenes": row["episodes"], "row": row,
                                                     "budget": run["config"]["train"]["episodes"]})
    for rows in per_task.values():
        rows.sort(key=lambda r: r["seed"])
    names = {task: f"{task}_seed{rows[0]['seed']}" for task, rows in per_task.items()}  # the lowest seed's network
    kept_files = [out / "checkpoints" / f"{n}{ext}" for n in names.values() for ext in (".pt", ".eval.json")]
    refuse_overwrite([out / "summary.json", *kept_files], overwrite)
    result = {}
    for task, rows in sorted(per_task.items()):
        success = [r["success"] for r in rows]
        iqm, lo, hi = stats.iqm_ci([success])
        result[task] = {"success_iqm": iqm, "ci_low": lo, "ci_high": hi, "seeds": [r["seed"] for r in rows],
                        "success": success, "scenes_per_seed": sorted({r["scenes"] for r in rows}),
                        "budget_episodes": sorted({r["budget"] for r in rows}), "backend": "highway"}
        first = rows[0]
        kept = checkpoint.load(first["row"]["checkpoint"])
        name = names[task]
        (out / "checkpoints").mkdir(parents=True, exist_ok=True)
        checkpoint.save(out / "checkpoints" / f"{name}.pt", {k: kept[k] for k in KEPT if k in kept})
        evaluation = {**first["row"], "checkpoint": f"{name}.pt", "trained_from": first["row"]["checkpoint"]}
        (out / "checkpoints" / f"{name}.eval.json").write_text(json.dumps(evaluation, indent=1) + "\n")
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(result, indent=1) + "\n")
    for task, r in result.items():
        print(f"{task:>8}: success IQM {r['success_iqm']:.3f} [{r['ci_low']:.3f}, {r['ci_high']:.3f}], "
              f"{len(r['seeds'])} seeds x {r['scenes_per_seed']} scenes, budget {r['budget_episodes']} episodes")
    print(f"wrote {out / 'summary.json'}")


def pooled(rows: list[dict[str, Any]], baseline: str) -> list[dict[str, Any]]:
    """One `all` row per variant that ran every task the baseline ran (two or more): the mean over tasks of its
    success and of its difference to the baseline, with seeds resampled within each task (and each group)."""
    by_variant: dict[str, dict[str, dict[str, Any]]] = {}
    for r in rows:
        by_variant.setdefault(r["variant"], {})[r["task"]] = r
    tasks = sorted(by_variant.get(baseline, {}))
    out = []
    for name, cells in by_variant.items():
        if name == baseline or len(tasks) < 2 or not set(tasks) <= set(cells):
            continue
        per_task = [cells[t]["success"] for t in tasks]
        mean, lo, hi = stats.stratified_ci(per_task, lambda *xs: np.mean([x.mean(-1) for x in xs], axis=0))
        iqm, iqm_lo, iqm_hi = stats.iqm_ci(per_task)
        d, dlo, dhi = stats.pooled_diff_ci([(cells[t]["success"], by_variant[baseline][t]["success"]) for t in tasks])
        out.append({"variant": name, "task": "all", "tasks": tasks, "seeds": [cells[t]["seeds"] for t in tasks],
                    "scenes": sorted({n for t in tasks for n in cells[t]["scenes"]}),
                    "budget_episodes": cells[tasks[0]]["budget_episodes"], "changed": cells[tasks[0]]["changed"],
                    "success": [x for t in tasks for x in cells[t]["success"]],
                    "mean": float(mean), "ci_low": float(lo), "ci_high": float(hi), "iqm": iqm, "iqm_low": iqm_lo,
                    "iqm_high": iqm_hi, "diff": d, "diff_low": dlo, "diff_high": dhi})
    return out


def network_success(tables: list[Path]) -> dict[str, list[float]]:
    """task -> each network's success, from evaluate's evaluation.json tables (a network listed twice counts once)."""
    out: dict[str, dict[str, float]] = {}
    for row in own_task_rows(tables):
        out.setdefault(row["task"], {})[row["checkpoint"]] = row["success_rate"]
    return {task: list(by_checkpoint.values()) for task, by_checkpoint in out.items()}


def planner_success(scene_files: list[Path]) -> dict[str, list[float]]:
    """task -> the planner's success scene by scene, from oracle.py's <task>_scenes.json files."""
    out = {}
    for path in scene_files:
        task = path.name.removesuffix("_scenes.json")
        scenes = json.loads(path.read_text()).get("scene_success") if task != path.name else None
        if scenes is None:
            fail(f"{path} is not an oracle.py <task>_scenes.json: give those files to --planner")
        if task in out:
            fail(f"two planner files for {task}: give --planner one <task>_scenes.json per task")
        out[task] = [float(s) for s in scenes]
    return out


def check_same_scenes(tables: list[Path], planner: dict[str, list[float]]) -> None:
    """Each network played the planner's scenes: as many from scene 0 (the evaluation stream's first are easier)."""
    for row in own_task_rows(tables):
        if row["task"] in planner and row["episodes"] != len(planner[row["task"]]):
            fail(f"{row['checkpoint']} played {row['episodes']} {row['task']} scenes, the planner "
                 f"{len(planner[row['task']])}: evaluate it with --episodes {len(planner[row['task']])}")


def compare(a: dict[str, list[float]], b: dict[str, list[float]], out: Path, baseline: str = "networks") -> None:
    """<out>/compare.json: per task and over the tasks, a recipe's networks' success (`a`: task -> one value per
    network) against a baseline's (`b`: per network, or the planner's per scene: `baseline` says which)."""
    tasks = sorted(a.keys() & b.keys())
    if not tasks:
        fail("the two sides share no task: evaluate the recipe on the baseline's tasks")
    result: dict[str, Any] = {"tasks": {}}
    for t in tasks:
        x, y = a[t], b[t]
        d, lo, hi = stats.diff_ci(x, y)
        iqm, iqm_lo, iqm_hi = stats.iqm_ci([x])
        # a planner's side is one value per scene: an IQM over scenes of 0s and 1s would say nothing
        theirs = dict(zip(("baseline_iqm", "baseline_iqm_low", "baseline_iqm_high"), stats.iqm_ci([y]))) \
            if baseline == "networks" else {}
        result["tasks"][t] = {"networks": len(x), f"baseline_{baseline}": len(y), "mean": float(np.mean(x)),
                              "iqm": iqm, "iqm_low": iqm_lo, "iqm_high": iqm_hi, "baseline_mean": float(np.mean(y)),
                              **theirs, "diff": d, "diff_low": lo, "diff_high": hi}
        print(f"{t:>8}: {np.mean(x):.3f} ({len(x)} networks) - {np.mean(y):.3f} ({len(y)} {baseline}) = {d:+.3f} "
              f"[{lo:+.3f}, {hi:+.3f}]")
    d, lo, hi = stats.pooled_diff_ci([(a[t], b[t]) for t in tasks])
    result["all"] = {"tasks": tasks, "diff": d, "diff_low": lo, "diff_high": hi,
                     "no_task_below_0": all(result["tasks"][t]["diff"] >= 0 for t in tasks)}
    print(f"     all: mean over {len(tasks)} tasks of the differences {d:+.3f} [{lo:+.3f}, {hi:+.3f}]")
    out.mkdir(parents=True, exist_ok=True)
    (out / "compare.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out / 'compare.json'}")


def main() -> None:
    ap = ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path("runs/ceiling"))
    ap.add_argument("--baseline", default="default", help="the variant the others are compared with")
    ap.add_argument("--out", type=Path, default=Path("results/ceiling"))
    ap.add_argument("--summary", type=Path, nargs="+", metavar="JSON",
                    help="evaluate's evaluation.json of the recipe's networks: write <out>/summary.json instead")
    ap.add_argument("--compare", type=Path, nargs="+", metavar="JSON",
                    help="evaluate's evaluation.json of a recipe's networks, compared with --against's")
    ap.add_argument("--against", type=Path, nargs="+", metavar="JSON", help="the baseline recipe's evaluation.json")
    ap.add_argument("--planner", type=Path, nargs="+", metavar="JSON",
                    help="with --compare, instead of --against: oracle.py's <task>_scenes.json, the planner's scenes")
    add_overwrite(ap)
    args = ap.parse_args()
    if (args.against and args.planner) or bool(args.compare) != bool(args.against or args.planner):
        fail("--compare goes with one of --against (a baseline recipe's evaluation.json) or "
             "--planner (oracle.py's <task>_scenes.json)")
    if args.compare:
        refuse_overwrite([args.out / "compare.json"], args.overwrite)
        if args.planner:
            planner = planner_success(args.planner)
            check_same_scenes(args.compare, planner)
            return compare(network_success(args.compare), planner, args.out, baseline="scenes")
        return compare(network_success(args.compare), network_success(args.against), args.out)
    if args.summary:
        return summary(args.summary, args.out, args.overwrite)
    refuse_overwrite([args.out / "variants.json", args.out / "variants.md"], args.overwrite)
    if not args.root.is_dir():
        fail(f"no directory {args.root}: pass --root, the directory of the variants' runs")
    found = variants(args.root)
    if args.baseline not in found:
        fail(f"no finished runs under {args.root / args.baseline}: train the baseline there first, "
             "or name another with --baseline")
    base_cfg = next(iter(found[args.baseline].values()))[0][2]["config"]
    rows = []
    for name, tasks in found.items():
        for task, runs in sorted(tasks.items()):
            success = [read_eval(d)["success_rate"] for _, d, _ in runs]
            scenes = {read_eval(d)["episodes"] for _, d, _ in runs}
            base = [read_eval(d)["success_rate"] for _, d, _ in found[args.baseline].get(task, [])]
            mean, lo, hi = stats.bootstrap_ci(success)
            iqm, iqm_lo, iqm_hi = stats.iqm_ci([success])
            d, dlo, dhi = stats.diff_ci(success, base) if name != args.baseline else (float("nan"),) * 3
            rows.append({"variant": name, "task": task, "seeds": [s for s, _, _ in runs], "scenes": sorted(scenes),
                         "budget_episodes": runs[0][2]["config"]["train"]["episodes"],
                         "changed": changed(runs[0][2]["config"], base_cfg), "success": success,
                         "mean": mean, "ci_low": lo, "ci_high": hi, "iqm": iqm, "iqm_low": iqm_lo,
                         "iqm_high": iqm_hi, "diff": d, "diff_low": dlo, "diff_high": dhi})
    rows += pooled(rows, args.baseline)
    args.out.mkdir(parents=True, exist_ok=True)
    strict = [{k: (None if isinstance(v, float) and v != v else v) for k, v in r.items()} for r in rows]  # NaN
    (args.out / "variants.json").write_text(json.dumps(strict, indent=1) + "\n")
    lines = [f"| variant | settings changed (vs `{args.baseline}`) | task | seeds | success, mean [95% CI] | IQM | "
             f"mean - {args.baseline} [95% CI] |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        setting = ", ".join(f"`{k}={v}`" for k, v in r["changed"].items()) or "-"
        diff = ("-" if r["variant"] == args.baseline else
                f"{r['diff']:+.3f} [{r['diff_low']:+.3f}, {r['diff_high']:+.3f}]")
        seeds = ("/".join(str(len(s)) for s in r["seeds"]) if r["task"] == "all" else len(r["seeds"]))
        lines.append(f"| {r['variant']} | {setting} | {r['task']} | {seeds} | {r['mean']:.3f} "
                     f"[{r['ci_low']:.3f}, {r['ci_high']:.3f}] | {r['iqm']:.3f} | {diff} |")
    (args.out / "variants.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {args.out / 'variants.json'}, {args.out / 'variants.md'}")


if __name__ == "__main__":
    main()
