"""`python -m trl_torchrl.reproduce`: the whole of Section IV, from nothing to `results/paper/`.

    python -m trl_torchrl.reproduce                      # 10 seeds, the paper's budgets -> results/paper/
    python -m trl_torchrl.reproduce --scale 0.05         # a quick look, written apart -> results/paper_scale0.05/
    python -m trl_torchrl.reproduce --stages report      # redraw from the runs already there

Stages, in order (each a Hydra multirun of the trainer, or a step over its runs):
  iva        IV.A: both algos from scratch on the three tasks, the default recipe (4000 episodes)
  iva_paper  IV.A again with recipe=paper, the paper's agent as stated (its own directory, paper_training_mlp)
  ivb        IV.B: every source's expert guiding every target, both algos (1000 episodes)
  ivc        IV.C: the from-scratch arms at the transfer budget, every target and algo
  crosseval  the final networks of seeds 0-2 of every IV.A cell, evaluated again in highway-env (the reference)
  report     the report over all of it, and the runs' summaries (no checkpoints) copied beside it
  summaries  only the copy of the runs' summaries, no report (not run unless named: for a study still partial)
Running it again continues where it stopped: finished runs are skipped, stopped ones resume, cross-evaluations
already written are kept.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import math
import multiprocessing
import shlex
import shutil
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import torch

from trl_torchrl import zoo
from trl_torchrl.apps import seed_list
from trl_torchrl.errors import ArgumentParser, fail, python
from trl_torchrl.evaluation import EVAL_SEED, checkpoint_episodes, summarize
from trl_torchrl.runs import CROSSEVAL_FILE, experiment_dir, finished_runs, read_crosseval, write_crosseval

STAGES = ("iva", "iva_paper", "ivb", "ivc", "crosseval", "report", "summaries")
DEFAULT_STAGES = STAGES[:-1]
# stage -> the experiment and its extra overrides
SWEEPS = {
    "iva": ("paper_training", []),
    "iva_paper": ("paper_training", ["recipe=paper", "experiment.name=paper_training_mlp"]),
    "ivb": ("paper_transfer", []),
    "ivc": ("tl_vs_scratch", []),
}
IVA_DIRS = ("paper_training", "paper_training_mlp")
# the report's runs: other experiments' runs under the study's root (results/transfer_variant's arms) stay out of it
STUDY_EXPERIMENTS = (*IVA_DIRS, "paper_transfer", "tl_vs_scratch")
# what the committed study keeps of a run: enough to rebuild every table and figure
SUMMARY_FILES = ("run.json", "eval.json", CROSSEVAL_FILE)


def study_dirs(runs_dir: Path, out: Path | None, scale: float) -> tuple[Path, Path]:
    """The study's runs root and report directory; a scaled study is written apart from the full one."""
    suffix = "" if scale == 1 else f"_scale{scale:g}"
    return Path(runs_dir) / f"paper{suffix}", Path(out) if out else Path("results") / f"paper{suffix}"


def sweep_command(stage: str, root: Path, scale: float, seeds: list[int], jobs: int) -> list[str]:
    experiment, extra = SWEEPS[stage]
    return [sys.executable, "-m", "trl_torchrl.train", "-m", f"+experiment={experiment}", f"runs_dir={root}",
            f"experiment.scale={scale:g}", f"train.seeds=[{','.join(map(str, seeds))}]", "train.progress=false",
            f"hydra.launcher.n_jobs={jobs}", *extra]


def iva_runs(root: Path, scale: float, seeds: list[int] | None = None) -> list[tuple[Path, dict]]:
    """The finished IV.A runs (both recipes) of the study under `root`, of `seeds` where given."""
    dirs = [root / experiment_dir(name, scale) for name in IVA_DIRS]
    return [(d, m) for path in dirs if path.is_dir() for d, m in finished_runs(path)
            if seeds is None or m["seed"] in seeds]


def crosseval_one(run_dir: Path, meta: dict, episodes: int, batched_episodes: int) -> tuple[Path, str]:
    """Write one run's CROSSEVAL_FILE: its final network (last.pt) on `episodes` fixed highway-env scenes and on
    the first `batched_episodes` fixed batched scenes (a prefix of the stream, as eval.json's), scene by scene on
    both backends, so the report can resample scenes; returns the file and a progress line."""
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    last = run_dir / "checkpoints" / "last.pt"
    episodes_run, _ = checkpoint_episodes(last, meta["task"], episodes, "highway")
    batched_run, _ = checkpoint_episodes(last, meta["task"], batched_episodes, "batched")
    metrics = {**summarize(episodes_run), "task": meta["task"], "algo": meta["algo"], "seed": meta["seed"],
               "eval_seed": EVAL_SEED, "eval_backend": "highway",
               "scene_success": [int(e["success"]) for e in episodes_run],
               "batched_scene_success": [int(e["success"]) for e in batched_run]}
    line = (f"{run_dir.name}: highway success {metrics['success_rate']:.2f} ({episodes} scenes), batched "
            f"{summarize(batched_run)['success_rate']:.2f} ({batched_episodes} scenes), "
            f"{time.perf_counter() - t0:.0f} s")
    return write_crosseval(run_dir, metrics), line


def crosseval(root: Path, scale: float, seeds: list[int], episodes: int, batched_episodes: int = 2000,
              jobs: int = 1) -> list[Path]:
    """Cross-evaluate the given seeds of every IV.A run under `root` (`crosseval_one`), `jobs` runs at once (one
    process each); runs that have a CROSSEVAL_FILE are skipped. Returns the files written."""
    chosen = iva_runs(root, scale, seeds)
    todo = [(d, m) for d, m in chosen if read_crosseval(d) is None]
    if len(todo) < len(chosen):
        print(f"crosseval: {len(chosen) - len(todo)} of {len(chosen)} runs already hold {CROSSEVAL_FILE}, kept "
              "(delete it to evaluate that run again)", flush=True)
    written = []

    def done(path: Path, line: str) -> None:
        written.append(path)
        print(f"crosseval {len(written)}/{len(todo)} {line}", flush=True)

    if jobs == 1 or len(todo) < 2:
        for d, m in todo:
            done(*crosseval_one(d, m, episodes, batched_episodes))
    else:
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            try:
                for future in as_completed([pool.submit(crosseval_one, d, m, episodes, batched_episodes)
                                            for d, m in todo]):
                    done(*future.result())
            except BaseException:
                pool.shutdown(cancel_futures=True)  # a failure stops the queue, not after hours of the rest
                raise
    return written


def copy_summaries(root: Path, dest: Path) -> int:
    """Copy each finished run's SUMMARY_FILES and its episodes.csv (gzipped) under `dest`, keeping the layout
    `<experiment>/<run>/`; returns how many runs."""
    n = 0
    for run_dir, _ in finished_runs(root):
        target = dest / run_dir.relative_to(root)
        target.mkdir(parents=True, exist_ok=True)
        for name in SUMMARY_FILES:
            if (run_dir / name).is_file():
                shutil.copy2(run_dir / name, target / name)
        compact_csv(run_dir / "episodes.csv", target / "episodes.csv.gz")
        n += 1
    return n


def _six_digits(value: str) -> str:
    if "." not in value and "e" not in value:
        return value  # integers (and text) as they are
    try:
        short = f"{float(value):.6g}"
    except ValueError:
        return value
    return short if any(c in short for c in ".ena") else short + ".0"  # still read back as a float


def compact_csv(src: Path, dest: Path) -> None:
    """Copy the CSV file `src` gzipped to `dest`, its decimals to six significant digits: what a figure can show,
    so the committed study's summaries stay small. A `dest` that already holds these rows is left as it is (a gzip
    file's header carries its writing time: copying the same runs again changes no committed file)."""
    text = io.StringIO()
    with src.open(newline="") as f:
        out = csv.writer(text, lineterminator="\n")
        rows = csv.reader(f)
        out.writerow(next(rows))
        for row in rows:
            out.writerow([_six_digits(v) for v in row])
    data = text.getvalue().encode()
    if dest.is_file():
        try:
            if gzip.decompress(dest.read_bytes()) == data:
                return
        except (OSError, EOFError):  # not a gzip file, or a cut one: written again below
            pass
    dest.write_bytes(gzip.compress(data, 9, mtime=0))


def publish_zoo(root: Path, scale: float, episodes: int) -> None:
    """Ship the seed-0 best network of every IV.A cell (both recipes) as the package's zoo, each evaluated on
    `episodes` fixed scenes of the batched backend."""
    for run_dir, meta in iva_runs(root, scale):
        if meta["seed"] == 0:
            results, _ = checkpoint_episodes(run_dir / "checkpoints" / "best.pt", meta["task"], episodes, "batched")
            entry = zoo.publish(run_dir, {**summarize(results), "eval_backend": "batched"})
            print(f"zoo: {zoo.describe(entry)}")


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser(prog="python -m trl_torchrl.reproduce", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scale", type=float, default=1.0, help="budget factor (1: the paper's; <1: a quick look)")
    parser.add_argument("--seeds", type=seed_list, default=list(range(10)), help="seeds per cell (default 0-9)")
    parser.add_argument("--stages", nargs="+", choices=STAGES, default=list(DEFAULT_STAGES), help="stages to run")
    parser.add_argument("--jobs", type=int, default=2,
                        help="grid cells trained (or runs cross-evaluated) at once, one process each")
    parser.add_argument("--runs-dir", type=Path, default=Path("runs"),
                        help="where the study's runs go, in its directory paper[_scale<S>]/ (default: runs)")
    parser.add_argument("--out", type=Path, default=None, help="report directory (default results/paper[_scaleS])")
    parser.add_argument("--crosseval-seeds", type=seed_list, default=[0, 1, 2], help="IV.A seeds cross-evaluated")
    parser.add_argument("--crosseval-episodes", type=int, default=400,
                        help="highway-env scenes per cross-evaluation (why 400: results/README.md, Cross-evaluation)")
    parser.add_argument("--crosseval-batched-episodes", type=int, default=2000,
                        help="batched scenes per cross-evaluation (cheap: they narrow the difference's interval)")
    parser.add_argument("--publish-zoo", action="store_true",
                        help="after the stages, ship the IV.A seed-0 networks as the package's zoo")
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    args = parser.parse_args(argv)
    if (min(args.scale, args.jobs, args.crosseval_episodes, args.crosseval_batched_episodes) <= 0
            or not math.isfinite(args.scale)):
        parser.error("--scale, --jobs, --crosseval-episodes and --crosseval-batched-episodes must be positive "
                     "(and --scale a finite number)")
    if args.publish_zoo and args.scale != 1:
        parser.error(f"--publish-zoo replaces the shipped agents (trl_torchrl/zoo) with the study's: it takes the "
                     f"paper's budgets, --scale 1 (got {args.scale:g}); drop --publish-zoo for a quick look")
    for flag, path in (("--out", args.out), ("--runs-dir", args.runs_dir)):
        if path is not None and path.exists() and not path.is_dir():
            parser.error(f"{flag} {path} is a file: give a directory")
    root, out = study_dirs(args.runs_dir, args.out, args.scale)
    if {"iva", "crosseval"} <= set(args.stages):  # else the crosseval stage names what it finds missing
        done = {m["seed"] for _, m in iva_runs(root, args.scale)}
        untrained = sorted(set(args.crosseval_seeds) - set(args.seeds) - done)
        if untrained:
            parser.error(f"--crosseval-seeds {','.join(map(str, untrained))}: neither among the --seeds the iva stage "
                         f"trains ({','.join(map(str, args.seeds))}) nor finished under {root}: pass --crosseval-seeds "
                         "some of those")
    started = time.perf_counter()
    for stage in [s for s in STAGES if s in args.stages]:
        t0 = time.perf_counter()
        print(f"== {stage} ({root})", flush=True)
        if stage in SWEEPS:
            command = sweep_command(stage, root, args.scale, args.seeds, args.jobs)
            print(shlex.join([python(), *command[1:]]), flush=True)  # as a user would paste it
            if not args.dry_run and subprocess.run(command).returncode != 0:
                sys.exit(f"error: stage {stage} failed (see above); fix it and run the same command again to go on")
        elif args.dry_run and stage == "crosseval":
            chosen = [d for d, _ in iva_runs(root, args.scale, args.crosseval_seeds)]
            print(f"would cross-evaluate the IV.A runs of seeds {','.join(map(str, args.crosseval_seeds))} under "
                  f"{root} on {args.crosseval_episodes} highway-env and {args.crosseval_batched_episodes} batched "
                  f"scenes each ({len(chosen)} there now, {sum(read_crosseval(d) is not None for d in chosen)} "
                  "of them already cross-evaluated and kept)", flush=True)
        elif args.dry_run:  # summaries, report
            print(f"would copy the summaries of the finished runs under {root} to {out / 'runs'}"
                  + (f" and write the report into {out}" if stage == "report" else ""), flush=True)
        elif stage == "crosseval":
            runs = iva_runs(root, args.scale)
            seeds = sorted({m["seed"] for _, m in runs})
            if not set(seeds) & set(args.crosseval_seeds):
                fail(f"no finished IV.A run of seeds {','.join(map(str, args.crosseval_seeds))} under {root}"
                     + (f" (it holds seeds {','.join(map(str, seeds))})" if seeds else "")
                     + ": run the iva stage first, or point --runs-dir, --scale and --crosseval-seeds at the study's "
                     "runs")
            crosseval(root, args.scale, args.crosseval_seeds, args.crosseval_episodes, args.crosseval_batched_episodes,
                      args.jobs)
        elif stage in ("report", "summaries"):
            copied = copy_summaries(root, out / "runs")
            print(f"{copied} runs' summaries -> {out / 'runs'}", flush=True)
            # the report also reads summaries copied earlier; a copy of nothing is a wrong --runs-dir or --scale
            if not (copied if stage == "summaries" else finished_runs(out / "runs")):
                fail(f"no finished runs under {root}" + ("" if stage == "summaries" else
                     f", nor their summaries under {out / 'runs'}") + ": run the training stages first, or point "
                     "--runs-dir and --scale at the study's runs")
            if stage == "report":
                from trl_torchrl.report import write_report

                try:  # the stage's job is to rebuild the report: it replaces the one there, and says so
                    report = write_report(out / "runs", out, experiments=STUDY_EXPERIMENTS, overwrite=True)
                except FileNotFoundError as err:
                    fail(f"{err}: run the training stages first, or point --runs-dir and --scale at the study's "
                         "runs")
                print(f"{len(report['figures'])} figures, summary.md -> {out}"
                      + (" (the report there replaced)" if report["replaced"] else ""))
        print(f"== {stage} done in {(time.perf_counter() - t0) / 60:.1f} min", flush=True)
    if args.publish_zoo and args.dry_run:
        print(f"would ship the IV.A seed-0 networks under {root} as the package's zoo (trl_torchrl/zoo)", flush=True)
    elif args.publish_zoo:
        publish_zoo(root, args.scale, 200)
    print(f"study: {(time.perf_counter() - started) / 60:.1f} min")


if __name__ == "__main__":
    main()
