"""Does a transfer variant help where the paper's three rules do not? Each pair's transfer arms against scratch.

    python benchmarks/transfer_variant.py [--root runs/paper ...] [--algo dueling] [--out results/transfer_variant]
        [--arm NAME=EXPERIMENT ...] [--drop ARM ...] [--scratch EXPERIMENT]

Reads, under the study's root (`python -m trl_torchrl.reproduce` and `+experiment=transfer_variant`; several roots
are read as one, e.g. further seeds trained apart), per source ->
target pair (source != target) and seed: the variant's runs (transfer_variant_avg/, transfer=warmstart), the paper's
three-rule runs (paper_transfer/), any further arm named with --arm (its runs under <root>/EXPERIMENT/; naming
variant or paper points that arm elsewhere, --drop leaves one out) and the from-scratch runs at the same budget
(tl_vs_scratch/, or --scratch's). Per pair and arm,
each against scratch, with 95% percentile-bootstrap intervals over seeds (the two groups resampled apart):
  final success   the final greedy evaluation (eval.json: 200 fixed batched scenes), TL - scratch
  jumpstart       training success over the first 50 episodes, TL - scratch
  threshold ratio episodes until the 100-episode training success reaches the target's threshold, median TL /
                  median scratch (a run that never reaches it counts as the budget: in the ratio's favour of
                  scratch). The threshold is 0.9 x the scratch arm's training success over its last 100 episodes
                  (mean over seeds), so it asks the same of every target (a fixed one that an easy target's
                  scratch runs meet at once cannot tell the arms apart); `--threshold` fixes one instead.
The verdict rule (issue "make transfer help"): an arm helps on a pair when final success TL - scratch >= 0 with the
interval's low end >= -0.02, the jumpstart is > 0 and the threshold ratio is <= 0.5.
Writes <out>/summary.json, summary.md and curves.png (training success, mean over seeds, 100-episode average).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from _common import add_overwrite, refuse_overwrite, runs_of
from matplotlib.figure import Figure

from trl_torchrl.envs import TASKS
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.report import stats
from trl_torchrl.runs import read_episodes, read_eval

ARMS = {"variant": "transfer_variant_avg", "paper": "paper_transfer"}
SCRATCH = "tl_vs_scratch"
FIRST, WINDOW = 50, 100
COLORS = ("tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
REPO = Path(__file__).resolve().parents[1]


def measures(run_dirs: list[Path], threshold: float) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {"final": [], "jumpstart": [], "threshold": []}
    for d in run_dirs:
        success = read_episodes(d)["success"].to_numpy(float)
        hit = stats.time_to_threshold(success, threshold, WINDOW)
        out["final"].append(read_eval(d)["success_rate"])
        out["jumpstart"].append(stats.jumpstart(success, FIRST))
        out["threshold"].append(float(hit if hit is not None else success.size))
    return out


def ratio_ci(a: list[float], b: list[float], n_boot: int = 10_000, seed: int = 0) -> tuple[float, float, float]:
    """median(a) / median(b) and its percentile-bootstrap interval, the groups resampled apart."""
    a_, b_ = np.asarray(a), np.asarray(b)
    rng = np.random.default_rng(seed)
    boot = (np.median(a_[rng.integers(0, a_.size, (n_boot, a_.size))], 1)
            / np.median(b_[rng.integers(0, b_.size, (n_boot, b_.size))], 1))
    return float(np.median(a_) / np.median(b_)), float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975))


def compare(arm: dict[str, list[float]], scratch: dict[str, list[float]]) -> dict:
    final, jump = stats.diff_ci(arm["final"], scratch["final"]), stats.diff_ci(arm["jumpstart"], scratch["jumpstart"])
    ratio = ratio_ci(arm["threshold"], scratch["threshold"])
    rnd = lambda t: [round(v, 4) for v in t]  # noqa: E731
    return {"seeds": len(arm["final"]), "final_success_diff": rnd(final), "jumpstart_diff": rnd(jump),
            "threshold_ratio": rnd(ratio), "final_success_tl": round(float(np.mean(arm["final"])), 4),
            "final_success_scratch": round(float(np.mean(scratch["final"])), 4),
            # seed by seed (both arms sorted by seed): where an expert starts the target below exploring at random
            "jumpstart_by_seed": {"tl": rnd(arm["jumpstart"]), "scratch": rnd(scratch["jumpstart"])},
            "helps": bool(final[0] >= 0 and final[1] >= -0.02 and jump[0] > 0 and ratio[0] <= 0.5)}


def relative_name(root: Path) -> str:
    """A runs root as the repository-relative path it is (the basenames of two roots are often both `runs`);
    absolute where it lies outside the repository."""
    try:
        return str(root.resolve().relative_to(REPO))
    except ValueError:
        return str(root.resolve())


def plot(roots: list[Path], cells: dict, arms: dict[str, str], algo: str, out: Path,
         scratch: str = SCRATCH) -> None:
    """curves.png: per pair, each arm's training success (mean over seeds, seeds in brackets). An arm whose mean
    curve is another's, value for value (the variant's and its online network's: the average changes no training
    step), is drawn once, both names on it."""
    fig = Figure(figsize=(12, 6.8))
    axes = fig.subplots(2, 3, sharex=True, sharey=True).ravel()
    pairs = [(s, t) for t in TASKS for s in TASKS if s != t]
    for ax, (source, target) in zip(axes, pairs):
        drawn: list[tuple[list[str], int, np.ndarray, str]] = []  # names, seeds, mean curve, colour
        for label, dirs in (("scratch", cells["scratch"].get((target, None), [])),
                            *((a, cells[a].get((target, source), [])) for a in arms)):
            if dirs:
                curves = [stats.smooth(read_episodes(d)["success"].to_numpy(float), WINDOW) for d in dirs]
                n = min(map(len, curves))
                mean = np.mean([c[:n] for c in curves], 0)
                same = next((c for c in drawn if c[1] == len(dirs) and np.array_equal(c[2], mean)), None)
                if same is not None:
                    same[0].append(label)
                    continue
                color = "tab:blue" if label == "scratch" else COLORS[list(arms).index(label) % len(COLORS)]
                drawn.append(([label], len(dirs), mean, color))
        for names, seeds, mean, color in drawn:
            label = f"{names[0]} ({seeds})" if len(names) == 1 else \
                f"{' = '.join(names)} ({seeds}; the same training curve)"
            ax.plot(np.arange(1, mean.size + 1), mean, label=label, color=color)
        ax.set_title(f"{source} -> {target}", fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes:
        ax.legend(fontsize=7)
    fig.supxlabel("training episode")
    fig.supylabel(f"training success ({WINDOW}-episode average)")
    versus = "scratch" if scratch == SCRATCH else f"scratch ({scratch})"
    fig.suptitle(f"{algo}: training success of {', '.join(arms)} against {versus}, per source -> target pair "
                 f"(mean over seeds, seeds in brackets)\nruns under {', '.join(map(relative_name, roots))}",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=110)


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, action="append", default=None,
                        help="the study's runs root (repeatable: the roots' runs are pooled; default runs/paper)")
    parser.add_argument("--algo", default="dueling")
    parser.add_argument("--threshold", type=float, default=None,
                        help="training success of the threshold metric (default: 0.9 x scratch's final level)")
    parser.add_argument("--out", type=Path, default=Path("results/transfer_variant"))
    parser.add_argument("--arm", action="append", default=[], metavar="NAME=EXPERIMENT",
                        help="a further transfer arm: its runs under <root>/EXPERIMENT (repeatable; variant=... or "
                             "paper=... moves a default arm)")
    parser.add_argument("--drop", action="append", default=[], choices=sorted(ARMS), help="leave a default arm out")
    parser.add_argument("--scratch", default=SCRATCH, metavar="EXPERIMENT",
                        help=f"the from-scratch arm's experiment (default {SCRATCH})")
    add_overwrite(parser)
    args = parser.parse_args()
    refuse_overwrite([args.out / n for n in ("summary.json", "summary.md", "curves.png")], args.overwrite)
    roots = args.root or [Path("runs/paper")]
    arms = {k: v for k, v in ARMS.items() if k not in args.drop}
    for text in args.arm:
        name, sep, experiment = text.partition("=")
        if not (sep and name and experiment) or name == "scratch":
            parser.error(f"--arm {text!r}: give NAME=EXPERIMENT, e.g. --arm norules=transfer_norules "
                         "(the from-scratch arm: --scratch EXPERIMENT)")
        arms[name] = experiment
    cells = {arm: runs_of(roots, experiment, args.algo)
             for arm, experiment in {**arms, "scratch": args.scratch}.items()}
    pairs, lines = [], []
    thresholds = {}
    for target in TASKS:
        scratch_dirs = cells["scratch"].get((target, None), [])
        if not scratch_dirs:
            continue
        final_level = np.mean([stats.asymptotic(read_episodes(d)["success"].to_numpy(float), WINDOW)
                               for d in scratch_dirs])
        threshold = 0.9 * final_level if args.threshold is None else args.threshold
        threshold = thresholds[target] = round(float(threshold), 4)
        scratch = measures(scratch_dirs, threshold)
        for source in [s for s in TASKS if s != target]:
            row = {"source": source, "target": target}
            for arm in arms:
                dirs = cells[arm].get((target, source), [])
                if dirs and len(scratch["final"]) > 1:
                    row[arm] = compare(measures(dirs, threshold), scratch)
                    r = row[arm]
                    lines.append(f"| {source} -> {target} | {arm} | {r['seeds']} | {r['final_success_tl']:.2f} vs "
                                 f"{r['final_success_scratch']:.2f} | " + " | ".join(
                                     f"{v[0]:+.2f} [{v[1]:+.2f}, {v[2]:+.2f}]" if k != "threshold_ratio" else
                                     f"{v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}]" for k, v in r.items()
                                     if k in ("final_success_diff", "jumpstart_diff", "threshold_ratio"))
                                 + f" | {'yes' if r['helps'] else 'no'} |")
            row["threshold"] = threshold
            pairs.append(row)
    if not lines:
        fail(f"no source -> target pair has finished {args.algo} runs of a transfer arm and of "
             f"scratch (two seeds or more) under {', '.join(map(str, roots))}: pass --root, or train them")
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {"algo": args.algo, "roots": [str(r) for r in roots], "arms": arms, "scratch": args.scratch,
               "thresholds": thresholds, "first": FIRST,
               "window": WINDOW, "pairs": pairs}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    table = ["| pair | arm | seeds | final success TL vs scratch | final TL - scratch | jumpstart TL - scratch | "
             "threshold ratio | helps |", "|---|---|---|---|---|---|---|---|", *lines]
    table += ["", "Thresholds (training success, 100-episode average): "
              + ", ".join(f"{t} {v:.2f}" for t, v in thresholds.items())]
    (args.out / "summary.md").write_text("\n".join(table) + "\n")
    plot(roots, cells, arms, args.algo, args.out, args.scratch)
    print("\n".join(table))
    print(f"wrote {args.out}/summary.json, summary.md, curves.png")


if __name__ == "__main__":
    main()
