"""Gathering finished runs from a sweep or runs directory: each run's record, training episodes and final eval."""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from trl_torchrl.runs import read_crosseval, read_episodes, read_run, recipe_of, run_files


@dataclass
class Run:
    path: Path
    task: str
    algo: str
    source: str | None  # expert's task; None: trained from scratch
    init: str  # scratch or expert (weight reuse)
    seed: int
    budget: str  # "4000 episodes" or "12000 steps": runs of one setting are only pooled at the same budget
    experiment: str
    episodes: pd.DataFrame  # episodes.csv
    eval: dict[str, Any]  # eval.json: final greedy evaluation
    recipe: str = "attention"  # recipe_of(config) and its variant's tag (`_variant_tag`): two recipes are never pooled
    crosseval: dict[str, Any] | None = None  # eval_highway.json: the final network evaluated again in highway-env

    @property
    def setting(self) -> tuple[str, str, str | None, str, str]:
        return self.task, self.algo, self.source, self.init, self.recipe

    @property
    def arm(self) -> str:
        """A short label: scratch, tl-<source> or tl-<source>-init."""
        if self.source is None:
            return "scratch"
        return f"tl-{self.source}" + ("-init" if self.init == "expert" else "")


def shown(path: str | Path) -> str:
    """`path` as a report writes it: relative to the working directory where it lies under it (a report names no
    machine's absolute paths), else as given. Links are not followed: a linked run keeps the name it has here."""
    try:
        return str(Path(path).absolute().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


DEFAULT_RECIPE = "attention"


def _variant_tag(config: dict[str, Any]) -> str:
    """"" for the paper's intersection-v0 and the recipe as its conf/recipe/ file states it; else "-<version>" for
    another intersection and "+average" / "+velocity_change" for the options that change which weights are evaluated
    or what the network sees: such runs are reported as recipes of their own, never pooled with the plain recipe's."""
    env, algo = config.get("env", {}), config.get("algo", {})
    version = env.get("version", "v0")
    tag = "" if version == "v0" else f"-{version}"
    if algo.get("average") is not None:
        tag += "+average"
    if env.get("velocity_change"):
        tag += "+velocity_change"
    return tag


def _budget(config: dict[str, Any]) -> str:
    train = config.get("train", {})
    return f"{train['frames']} steps" if train.get("frames") else f"{train.get('episodes')} episodes"


def load_runs(root: str | Path, experiments: Collection[str] | None = None) -> tuple[list[Run], list[str]]:
    """Finished runs under `root` (any depth), and notes on what was left out and why; with `experiments`, only the
    runs of those experiments (`experiment.name`), so runs of other studies kept beside them are not mistaken for
    more seeds of a setting (the setting does not say, say, which exploration an arm used).

    Where one setting (task, algo, transfer source, init, recipe) of one experiment has runs at several budgets, only
    the largest budget's runs are kept, so a scaled-down sweep never pools with a full one; experiments that train a
    setting at budgets of their own (tl_vs_scratch's 1000-episode baselines beside paper_training's 4000) keep
    theirs, and every table and claim compares runs at one budget. A seed is counted once per setting and budget."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root} is not a directory: point the report at a sweep or runs directory")
    runs, notes = [], []
    others: Counter[str] = Counter()
    for meta_path in run_files(root):
        run_dir = meta_path.parent
        meta = read_run(run_dir)
        if meta is None:
            notes.append(f"{shown(run_dir)}: unreadable run.json, skipped")
            continue
        if meta.get("status") != "finished":
            notes.append(f"{shown(run_dir)}: not finished ({meta.get('status')}), skipped")
            continue
        config = meta.get("config", {})
        experiment = config.get("experiment", {}).get("name", "")
        if experiments is not None and experiment not in experiments:
            others[experiment] += 1
            continue
        try:
            episodes = read_episodes(run_dir)
            final = json.loads((run_dir / "eval.json").read_text())
        except (OSError, ValueError) as err:
            notes.append(f"{shown(run_dir)}: {type(err).__name__} reading episodes.csv/eval.json, skipped")
            continue
        runs.append(Run(path=run_dir, task=meta["task"], algo=meta["algo"], source=meta["transfer"].get("source"),
                        init=meta["transfer"].get("init", "scratch"), seed=int(meta["seed"]), budget=_budget(config),
                        experiment=experiment, episodes=episodes, eval=final,
                        recipe=recipe_of(config) + _variant_tag(config), crosseval=read_crosseval(run_dir)))
    notes += [f"{n} runs of experiment {name or '(none)'} left out (not one of {', '.join(experiments or ())})"
              for name, n in sorted(others.items())]
    named = {r.experiment for r in runs}  # (of none at all, the caller's error says so)
    notes += [f"none of the finished runs under {root} is of experiment {name}"
              for name in experiments or () if runs and name not in named]
    by_experiment: dict[tuple, list[Run]] = defaultdict(list)
    for run in runs:
        by_experiment[(run.setting, run.experiment)].append(run)
    kept, seen = [], {}
    for group in by_experiment.values():
        budgets = Counter(r.budget for r in group)
        best = max(budgets, key=lambda b: (int(b.split()[0]), budgets[b]))
        for r in group:
            if r.budget != best:
                notes.append(f"{shown(r.path)}: budget {r.budget}, but the setting also has runs at {best}: left out")
            elif (r.setting, r.budget, r.seed) in seen:
                # The same seed of one setting at one budget twice (e.g. tl_vs_scratch's scratch arm beside
                # paper_training's) is one run repeated, not another sample: keep the first.
                first = seen[r.setting, r.budget, r.seed]
                hint = "" if first == r.experiment else "; where the two differ, name the experiments to count"
                notes.append(f"{shown(r.path)}: seed {r.seed} of this setting is counted already (experiment "
                             f"{first or '(none)'}), left out{hint}")
            else:
                seen[r.setting, r.budget, r.seed] = r.experiment
                kept.append(r)
    return sorted(kept, key=lambda r: (r.recipe, r.task, r.algo, r.arm, r.seed)), notes


def select(runs: list[Run], **where: Any) -> list[Run]:
    """The runs whose attributes equal all of `where` (e.g. task="left", source=None)."""
    return [r for r in runs if all(getattr(r, k) == v for k, v in where.items())]


def longest(runs: list[Run]) -> list[Run]:
    """The runs at the largest budget among `runs` (Section IV.A's full-length training, not a shorter baseline)."""
    if not runs:
        return []
    top = max(int(r.budget.split()[0]) for r in runs)
    return [r for r in runs if int(r.budget.split()[0]) == top]


def main_recipe(runs: list[Run]) -> str:
    """The recipe the claims and the transfer figures use: the default where any run has it, else the most common
    (runs from before the recipes, or of a custom agent, still get a report)."""
    recipes = Counter(r.recipe for r in runs)
    return DEFAULT_RECIPE if DEFAULT_RECIPE in recipes or not recipes else recipes.most_common(1)[0][0]
