r"""Cross-evaluation: agents trained on the batched backend against agents trained the same way in highway-env.

    python benchmarks/crosseval.py --batched results/fidelity/crosseval_attention/batched_summary.csv \
        --highway results/fidelity/crosseval_attention/summary.csv --task left --algo dueling [--margin 0.05]

Both summaries come from `benchmarks/learning.py` (greedy success in highway-env on the same evaluation scenes);
only the training backend differs. Prints each arm's per-seed success, the difference (batched - highway) with a
95% bootstrap interval over seeds (`trl_torchrl.report.stats.diff_ci`), and two verdicts: the point estimate within
`--margin`, and the whole interval within it (equivalence, which needs more seeds the noisier the runs).
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
from _common import add_overwrite, refuse_overwrite

from trl_torchrl.apps import existing_file
from trl_torchrl.envs import TASKS
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.report import stats


def arm(path: str, task: str, algo: str) -> pd.DataFrame:
    rows = pd.read_csv(path)
    rows = rows[(rows["task"] == task) & (rows["algo"] == algo)]
    if rows.empty:
        fail(f"{path} has no {task}/{algo} rows: run benchmarks/learning.py with --grid {task}:{algo}:0,1,2")
    return rows.sort_values("seed")


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batched", required=True, type=existing_file,
                        help="learning.py summary.csv of the batched-trained agents")
    parser.add_argument("--highway", required=True, type=existing_file,
                        help="learning.py summary.csv of the highway-trained agents")
    parser.add_argument("--task", default="left", choices=list(TASKS))
    parser.add_argument("--algo", default="dueling")
    parser.add_argument("--margin", type=float, default=0.05, help="the issue's 5 points")
    parser.add_argument("--out", default="", help="also write the result as JSON here")
    add_overwrite(parser)
    args = parser.parse_args()
    refuse_overwrite([args.out] if args.out else [], args.overwrite)

    b, h = arm(args.batched, args.task, args.algo), arm(args.highway, args.task, args.algo)
    if set(b["eval_episodes"]) != set(h["eval_episodes"]) or set(b["frames"]) != set(h["frames"]):
        fail("the two arms differ in training frames or evaluation episodes: rerun one to match")
    diff, lo, hi = stats.diff_ci(b["success_rate"], h["success_rate"])
    result = {"task": args.task, "algo": args.algo, "frames": int(b["frames"].iloc[0]),
              "eval_episodes": int(b["eval_episodes"].iloc[0]),
              "batched": b["success_rate"].round(4).tolist(), "highway": h["success_rate"].round(4).tolist(),
              "difference": diff, "difference_ci": [lo, hi], "margin": args.margin,
              "point_within_margin": abs(diff) <= args.margin,
              "ci_within_margin": bool(-args.margin <= lo and hi <= args.margin)}
    print(f"{args.task}/{args.algo}, {result['frames']} steps, {result['eval_episodes']} highway-env scenes: "
          f"batched-trained {result['batched']} (mean {b['success_rate'].mean():.3f}), highway-trained "
          f"{result['highway']} (mean {h['success_rate'].mean():.3f}); difference {diff:+.3f} "
          f"[{lo:+.3f}, {hi:+.3f}]; within {args.margin:.2f}: point {result['point_within_margin']}, "
          f"interval {result['ci_within_margin']}")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
