r"""Members in distribution: K seeds trained as members of one process against the same seeds as single runs.

    python benchmarks/members_vs_single.py --seeds 0-9 --frames 20000 --jobs 2 --runs-dir runs/members_vs_single \
        [-- extra Hydra overrides for every run]

Both arms train the default recipe on the batched backend (`env.batch_size` scenes per seed) through the real CLI
and the stacked learner: the single runs one seed per process (`seed=s`, the learner's one-member case), the members
all seeds in one process (`train.seeds=[...]`, one update vmapped over K members). So it tests whether sharing a
process and a learner changes what each member learns (results/members_vs_single/ predates commit 3a31112: its
single runs took TorchRL's DQNLoss path). Each run's greedy success on the fixed evaluation scenes
(eval.json) is one sample. Verdict rule: the members learn the same when the difference of mean success (members -
single) is within --tolerance and its 95% bootstrap interval contains 0. A finished run is skipped and a stopped one
resumed, so the script can be rerun until done. Writes <out>/summary.json / summary.csv and verdict.json; last line:
`members_minus_single=... ci_low=... ci_high=... seeds=... verdict=...`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from _common import (add_overwrite, refuse_overwrite, require_results, run_grid, summary_files, train_command,
                     write_summary)

from trl_torchrl.apps import positive_int, seed_list
from trl_torchrl.envs import TASKS
from trl_torchrl.errors import ArgumentParser
from trl_torchrl.report import stats
from trl_torchrl.runs import is_finished, read_eval


def main() -> None:
    ap = ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=seed_list, default="0-9", help="'0-9' or '0,1,2'")
    ap.add_argument("--task", default="left", choices=list(TASKS))
    ap.add_argument("--algo", default="dueling")
    ap.add_argument("--frames", type=positive_int, default=20000)
    ap.add_argument("--batch-size", type=positive_int, default=64, help="scenes per seed (env.batch_size)")
    ap.add_argument("--eval-episodes", type=positive_int, default=200)
    ap.add_argument("--jobs", type=positive_int, default=2)
    ap.add_argument("--tolerance", type=float, default=0.03)
    ap.add_argument("--runs-dir", default="runs/members_vs_single")
    ap.add_argument("--out", default="results/members_vs_single")
    ap.add_argument("overrides", nargs="*", help="extra Hydra overrides for every run")
    add_overwrite(ap)
    args = ap.parse_args()
    out = Path(args.out)
    refuse_overwrite([*summary_files(out), out / "verdict.json"], args.overwrite)

    seeds = args.seeds
    runs = Path(args.runs_dir)
    common = [f"task={args.task}", f"algo={args.algo}", "env.backend=batched", f"env.batch_size={args.batch_size}",
              f"train.frames={args.frames}", "train.eval_backend=batched",
              f"train.final_eval_episodes={args.eval_episodes}", "train.eval_every=0", *args.overrides]
    jobs = []
    for s in seeds:
        cmd = train_command(runs / "single", f"{args.task}_{args.algo}_scratch_seed{s}", [*common, f"seed={s}"])
        if cmd:
            jobs.append(cmd)
    member_dirs = [runs / "members" / f"{args.task}_{args.algo}_scratch_seed{s}" for s in seeds]
    if not all(is_finished(d) for d in member_dirs):
        jobs.insert(0, [sys.executable, "-m", "trl_torchrl.train", f"runs_dir={runs / 'members'}",
                        f"train.seeds=[{','.join(map(str, seeds))}]", "train.progress=false", *common])
    (runs / "members").mkdir(parents=True, exist_ok=True)
    run_grid(jobs, args.jobs)
    require_results(runs / arm / f"{args.task}_{args.algo}_scratch_seed{s}" / "eval.json"
                    for arm in ("single", "members") for s in seeds)

    rows = []
    for arm in ("single", "members"):
        for s in seeds:
            ev = read_eval(runs / arm / f"{args.task}_{args.algo}_scratch_seed{s}")
            rows.append({"arm": arm, "seed": s, "success_rate": ev["success_rate"], "return": ev["return"],
                         "eval_episodes": ev["episodes"], "train_episodes": ev["train_episodes"],
                         "train_frames": ev["train_frames"], "eval_backend": ev["eval_backend"]})
    single = [r["success_rate"] for r in rows if r["arm"] == "single"]
    members = [r["success_rate"] for r in rows if r["arm"] == "members"]
    diff, lo, hi = stats.diff_ci(members, single)
    verdict = "same" if abs(diff) <= args.tolerance and lo <= 0 <= hi else "differ"
    write_summary(out, rows)
    (out / "verdict.json").write_text(json.dumps({
        "members_minus_single": diff, "ci_low": lo, "ci_high": hi, "seeds": seeds, "tolerance": args.tolerance,
        "single_mean": sum(single) / len(single), "members_mean": sum(members) / len(members),
        "single_iqm": stats.iqm(single), "members_iqm": stats.iqm(members), "verdict": verdict,
        "command": " ".join(sys.argv)}, indent=2))
    print(f"members_minus_single={diff:+.3f} ci_low={lo:+.3f} ci_high={hi:+.3f} seeds={len(seeds)} "
          f"verdict={verdict}")


if __name__ == "__main__":
    main()
