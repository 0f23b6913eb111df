"""Transfer experiment (paper IV.C, Figs. 11-12): dueling DQN on a target task with and without an expert.

    python benchmarks/transfer.py --expert runs/learning/straight_dueling_scratch_seed0/checkpoints/best.pt \
        --target left --seeds 0 1 2 --frames 12000 --runs-dir runs/learning --out results/transfer

Both arms get the same budget of env steps and the same seeds; runs carry the trainer's default names
(`<target>_dueling_scratch_seed<s>`, `<target>_dueling_tl-<source>_seed<s>`), so scratch runs of the learning
benchmark in the same runs directory are reused, not retrained; the transfer arm uses the three-rule exploration
(default beta0 and T_tran, conf/transfer/default.yaml). Reports per arm, over seeds: jumpstart (mean return of the
first 50 episodes), episodes to 80% training success (rolling 100), final greedy success on 100 fixed scenes, and
draws cumulative reward (Fig. 11) and TD loss (Fig. 12) per episode, mean across seeds with a 95% bootstrap band.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from _common import episodes_to_success, run_grid, train_command
from scipy import stats

from trl_torchrl import checkpoint


def band(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over seeds (rows) and a 95% bootstrap interval of it, per column."""
    mean = curves.mean(0)
    if curves.shape[0] < 2:
        return mean, mean, mean
    res = stats.bootstrap((curves,), np.mean, axis=0, n_resamples=1000, confidence_level=0.95,
                          random_state=0, method="percentile")
    return mean, res.confidence_interval.low, res.confidence_interval.high


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--expert", required=True, help="expert checkpoint (a source run's checkpoints/best.pt)")
    parser.add_argument("--target", default="left")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--frames", type=int, default=12000)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--runs-dir", default="runs/learning")
    parser.add_argument("--out", default="results/transfer")
    parser.add_argument("overrides", nargs="*", help="extra Hydra overrides for every run")
    args = parser.parse_args()

    runs_dir = Path(args.runs_dir)
    source = checkpoint.load(args.expert)["config"]["task"]["name"]
    arms = {"scratch": [], "transfer": [f"transfer.checkpoint={Path(args.expert).resolve()}",
                                        f"transfer.source={source}"]}
    names = {"scratch": "scratch", "transfer": f"tl-{source}"}
    jobs = []
    for arm, extra in arms.items():
        for seed in args.seeds:
            cmd = train_command(runs_dir, f"{args.target}_dueling_{names[arm]}_seed{seed}",
                                [f"task={args.target}", "algo=dueling", f"seed={seed}", f"train.frames={args.frames}",
                                 "train.final_eval_episodes=100", *extra, *args.overrides])
            if cmd:
                jobs.append(cmd)
    run_grid(jobs, args.jobs)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary, curves = {}, {}
    for arm in arms:
        run_dirs = [runs_dir / f"{args.target}_dueling_{names[arm]}_seed{s}" for s in args.seeds]
        dfs = [pd.read_csv(d / "episodes.csv") for d in run_dirs]
        evals = [json.loads((d / "eval.json").read_text()) for d in run_dirs]
        n = min(len(d) for d in dfs)
        curves[arm] = {"cum_return": np.stack([d["return"].cumsum().to_numpy()[:n] for d in dfs]),
                       # episodes before the first update (warm-up) have no TD loss: the curve starts after them
                       "td_loss": np.stack([d["td_loss"].rolling(20, min_periods=1).mean().to_numpy()[:n]
                                            for d in dfs])}
        first = int(np.max(np.argmax(~np.isnan(curves[arm]["td_loss"]), axis=1)))
        curves[arm]["td_loss_start"] = first
        reach = [episodes_to_success(d / "episodes.csv") for d in run_dirs]
        summary[arm] = {
            "seeds": args.seeds, "frames": args.frames, "source": source if arm == "transfer" else None,
            "jumpstart_return_first50": [float(d["return"].head(50).mean()) for d in dfs],
            "success_first200": [float(d["success"].head(200).mean()) for d in dfs],
            "episodes_to_80pct_success": reach,
            "final_success_rate": [e["success_rate"] for e in evals],
            "final_no_collision_rate": [e["no_collision_rate"] for e in evals],
            "final_return": [e["return"] for e in evals],
            "eval_episodes": evals[0]["episodes"],
            "train_episodes": [e["train_episodes"] for e in evals],
        }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for arm, color in (("scratch", "tab:blue"), ("transfer", "tab:orange")):
        for ax, key in zip(axes, ("cum_return", "td_loss")):
            start = curves[arm].get(f"{key}_start", 0)
            mean, lo, hi = band(curves[arm][key][:, start:])
            x = np.arange(start + 1, start + len(mean) + 1)
            ax.plot(x, mean, color=color, label=f"dueling DQN{' + TL' if arm == 'transfer' else ''}")
            ax.fill_between(x, lo, hi, color=color, alpha=0.25)
    axes[0].set(title=f"Fig. 11: cumulative reward ({args.target})", xlabel="episode", ylabel="cumulative reward")
    axes[1].set(title="Fig. 12: TD loss (rolling 20 episodes)", xlabel="episode", ylabel="mean TD loss")
    for ax in axes:
        ax.legend()
    fig.suptitle(f"mean of {len(args.seeds)} seeds, 95% bootstrap band; {args.frames} env steps per run")
    fig.tight_layout()
    fig.savefig(out / "tl_vs_scratch.png", dpi=110)

    for arm, s in summary.items():
        print(f"{arm:>8}: jumpstart {np.mean(s['jumpstart_return_first50']):.2f} "
              f"{[round(v, 2) for v in s['jumpstart_return_first50']]}  success(first 200) "
              f"{np.mean(s['success_first200']):.2f}  final success {np.mean(s['final_success_rate']):.2f} "
              f"{s['final_success_rate']} ({s['eval_episodes']} scenes)  episodes to 80%: "
              f"{s['episodes_to_80pct_success']}")


if __name__ == "__main__":
    main()
