"""The zoo: trained agents shipped with the package (the canonical study's seed-0 network per task, algo and recipe),
so that transfer works on a fresh machine. `index.json` lists them with the evaluation each had when published.

    python -m trl_torchrl.evaluate --zoo            # list and evaluate the shipped agents
    python -m trl_torchrl.reproduce --publish-zoo   # replace them with the study's seed-0 networks
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from trl_torchrl import checkpoint
from trl_torchrl.runs import read_run, recipe_of, write_json

ZOO_DIR = Path(__file__).parent
INDEX = "index.json"
# what a shipped checkpoint keeps of a run's best.pt: enough to load, check and evaluate the network
KEPT = ("config", "specs", "qnet", "eval")


def entries(zoo_dir: Path | None = None) -> list[dict[str, Any]]:
    """The shipped agents (or those of `zoo_dir`), as index.json lists them (empty where there is no index)."""
    try:
        return json.loads((Path(zoo_dir or ZOO_DIR) / INDEX).read_text())
    except OSError:
        return []


def lookup(task: str, algo: str, recipe: str, zoo_dir: Path | None = None) -> tuple[Path, dict[str, Any]] | None:
    """The shipped agent of (task, algo, recipe) and its index entry, or None."""
    for entry in entries(zoo_dir):
        if (entry["task"], entry["algo"], entry["recipe"]) == (task, algo, recipe):
            return Path(zoo_dir or ZOO_DIR) / entry["file"], entry
    return None


def describe(entry: dict[str, Any]) -> str:
    e = entry["eval"]
    return (f"{entry['file']} ({entry['algo']} {entry['recipe']} on {entry['task']}, seed {entry['seed']}; "
            f"eval success {e['success_rate']:.2f} over {e['episodes']} {e['eval_backend']} scenes)")


def publish(run_dir: Path, evaluation: dict[str, Any], zoo_dir: Path | None = None) -> dict[str, Any]:
    """Ship run `run_dir`'s best network (its best.pt, trimmed to KEPT) into `zoo_dir`, with `evaluation` (the
    metrics of that network, with `episodes` and `eval_backend`) in the index; replaces the entry of the same
    (task, algo, recipe)."""
    zoo_dir = Path(zoo_dir or ZOO_DIR)
    meta = read_run(run_dir)
    ckpt = checkpoint.load(Path(run_dir) / "checkpoints" / "best.pt")
    entry = {"task": meta["task"], "algo": meta["algo"], "recipe": recipe_of(meta["config"]), "seed": meta["seed"],
             "run": Path(run_dir).name, "eval": {k: evaluation[k] for k in
                                                 ("success_rate", "collision_rate", "return", "episodes",
                                                  "eval_backend")}}
    entry["file"] = f"{entry['task']}_{entry['algo']}_{entry['recipe']}.pt"
    checkpoint.save(zoo_dir / entry["file"], {k: ckpt[k] for k in KEPT if k in ckpt})
    index = [e for e in entries(zoo_dir) if e["file"] != entry["file"]] + [entry]
    write_json(zoo_dir / INDEX, sorted(index, key=lambda e: e["file"]))
    return entry
