"""Is the planner's choice a function of the observation that another model class fits better than the network?

    python benchmarks/label_fit.py --states runs/imitation/left_observed_states.pt --task left --holdout 4 \
        --out results/ceiling/imitation/label_fit

`benchmarks/imitation.py` teaches the recipe's network the fair planner's actions (DAgger); the network reproduces
about 0.87 of them on states it has not trained on, where about 0.95 repeat under a fresh draw of the planner's
futures (`--repeat`). Here gradient-boosted trees (LightGBM, multiclass, on the flattened observation: every row's
presence, position, velocity and the clock, as the network reads them) are fitted to the same states and labels
(all of a DAgger run's rounds but `--holdout`), scored on the held-out round's states, and then drive the fixed
batched evaluation scenes greedily, as `imitation.py --refit` does with a fresh network. Trees split on single
coordinates at any resolution, so where they fit the held-out labels much better than the network, the
observation carries the choice and the network is what misses it.

Writes <out>/<task>.json: the states, the held-out round, per number of boosting rounds the training and held-out
accuracy, and the last model's driving (success, collisions, time-outs). Needs LightGBM (`pip install -e
'.[bench]'`).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from _common import add_overwrite, compose_config, refuse_overwrite
from imitation import evaluate
from tensordict.nn import TensorDictModule

from trl_torchrl.config import env_overrides_from
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.evaluation import EVAL_SEED


class TreePolicy(torch.nn.Module):
    """The booster's most probable action for each observation, as a TorchRL policy reads it."""

    def __init__(self, booster) -> None:
        super().__init__()
        self.booster = booster

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        flat = observation.reshape(-1, observation.shape[-2] * observation.shape[-1]).numpy()
        action = self.booster.predict(flat).argmax(-1)
        return torch.as_tensor(action, dtype=torch.long).reshape(observation.shape[:-2])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", required=True, help="the states and labels imitation.py saved (--states)")
    parser.add_argument("--task", default="left", choices=list(TASKS), help="the task the states were gathered on")
    parser.add_argument("--holdout", type=int, required=True, metavar="R", help="the round scored, left out of the fit")
    parser.add_argument("--rounds", default="100,300,1000", help="boosting rounds at which accuracy is read")
    parser.add_argument("--leaves", type=int, default=63, help="LightGBM num_leaves")
    parser.add_argument("--learning-rate", type=float, default=0.05)
    parser.add_argument("--eval-episodes", type=int, default=300)
    parser.add_argument("--out", default="results/ceiling/imitation/label_fit")
    add_overwrite(parser)
    args = parser.parse_args()
    if not Path(args.states).is_file():
        parser.error(f"--states {args.states}: no such file: save one with imitation.py --states")
    checkpoints = sorted({int(r) for r in args.rounds.split(",")})
    out = Path(args.out) / f"{args.task}.json"
    refuse_overwrite([out], args.overwrite)
    try:
        import lightgbm as lgb
    except (ImportError, OSError) as err:  # OSError: the wheel's libgomp is missing
        raise SystemExit(f"error: label_fit.py needs LightGBM ({err}): pip install -e '.[bench]'") from None
    data = torch.load(args.states)
    held = data["round"] == args.holdout
    if not held.any() or held.all():
        parser.error(f"--holdout {args.holdout}: {args.states} has rounds 0-{int(data['round'].max())}; hold out one "
                     "of them, not the only one")
    x = data["observation"].reshape(len(data["label"]), -1).numpy()
    y = data["label"].numpy()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    booster = lgb.train({"objective": "multiclass", "num_class": 3, "num_leaves": args.leaves,
                         "learning_rate": args.learning_rate, "num_threads": 1, "seed": 0, "deterministic": True,
                         "verbose": -1}, lgb.Dataset(x[~held.numpy()], y[~held.numpy()]), checkpoints[-1])
    fit_s = time.perf_counter() - t0
    accuracy = []
    for k in checkpoints:
        train = float(np.mean(booster.predict(x[~held.numpy()], num_iteration=k).argmax(-1) == y[~held.numpy()]))
        holdout = float(np.mean(booster.predict(x[held.numpy()], num_iteration=k).argmax(-1) == y[held.numpy()]))
        accuracy.append({"boosting_rounds": k, "train_accuracy": train, "holdout_accuracy": holdout})
        print(json.dumps(accuracy[-1]), flush=True)
    cfg = compose_config(f"task={args.task}", "env.backend=batched")
    env = make_env(args.task, seed=EVAL_SEED, backend="batched", batch_size=args.eval_episodes,
                   **env_overrides_from(dict(cfg.env)))
    if env.observation_spec["observation"].shape[1:].numel() != x.shape[1]:
        parser.error(f"{args.states} holds observations of {x.shape[1]} numbers, the default env's have "
                     f"{env.observation_spec['observation'].shape[1:].numel()}: gather them with the default env")
    policy = TensorDictModule(TreePolicy(booster), in_keys=["observation"], out_keys=["action"])
    driving = evaluate(env, policy, args.eval_episodes)
    env.close()
    row = {"task": args.task, "states": str(args.states), "states_total": len(y), "holdout_round": args.holdout,
           "holdout_states": int(held.sum()), "leaves": args.leaves, "learning_rate": args.learning_rate,
           "accuracy": accuracy, **driving, "fit_s": round(fit_s, 1)}
    print(json.dumps({k: v for k, v in row.items() if k != "accuracy"}), flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(row, indent=1) + "\n")


if __name__ == "__main__":
    main()
