"""Experiments as Hydra sweeps, the report and the notebook, on a tiny generated sweep; statistics on known inputs."""

from __future__ import annotations

import itertools
import json
import os
import shutil
from collections import Counter
from datetime import datetime
from pathlib import Path

import nbformat
import numpy as np
import pandas as pd
import pytest
from conftest import REPO, TINY, cli, rows, train
from nbclient import NotebookClient
from scipy import stats as scipy_stats

from trl_torchrl.report import FIGURES, build_figures, load_runs, stats, write_report
from trl_torchrl.report.__main__ import main as report_main
from trl_torchrl.report.claims import check_all
from trl_torchrl.runs import recipe_of
from trl_torchrl.report.tables import aggregate_iqm, crosseval, final_performance, transfer_matrix

SCALE = ["experiment.scale=0.001"]  # budgets shrink to 1-4 episodes; TINY fixes them at 4
# every sweep trains on the batched backend: 2 scenes per member, eager (compiling outlasts these runs)
MEMBER_SCENES = ["env.batch_size=2", "algo.compile=false"]


# Hydra's basic launcher runs a sweep's jobs in its own process, one after another: for the tests of what the jobs
# do, it saves the joblib workers' start-up (test_sweep_jobs_run_in_parallel and the failed-job test keep joblib).
SERIAL = ["hydra/launcher=basic"]


def sweep(runs_dir: Path, *overrides: str):
    return cli("trl_torchrl.train", "-m", f"runs_dir={runs_dir}", *TINY, *SCALE, *MEMBER_SCENES, *overrides)


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory) -> Path:
    """paper_training on left and straight through the joblib launcher (two jobs at a time on this machine), then
    paper_transfer into left and tl_vs_scratch's scratch arm."""
    runs = tmp_path_factory.mktemp("sweep")
    for args in (["+experiment=paper_training", "task=left,straight", "algo=dqn,dueling", "train.seeds=[0]"],
                 ["+experiment=paper_transfer", "transfer.source=left,straight", "task=left", "algo=dqn,dueling",
                  "train.seeds=[0,1]", *SERIAL],
                 ["+experiment=tl_vs_scratch", "task=left", "algo=dueling", "train.seeds=[0,1]", *SERIAL]):
        out = sweep(runs, *args)
        assert out.returncode == 0, out.stderr[-3000:]
    return runs


def _runs(sweep_dir: Path) -> set[str]:
    """The run directories of a sweep (its jobs' own directories hold no run)."""
    return {p.parent.name for p in sweep_dir.glob("*/run.json")}


def _finished(run_dir: Path) -> dict:
    meta = json.loads((run_dir / "run.json").read_text())
    assert meta["status"] == "finished"
    return meta


def test_experiment_sweeps_write_their_grid(tiny_sweep):
    training = tiny_sweep / "paper_training_scale0.001"
    names = _runs(training)
    assert names == {f"{t}_{a}_scratch_seed0" for t in ("left", "straight") for a in ("dqn", "dueling")}
    transfer = tiny_sweep / "paper_transfer_scale0.001"
    for algo in ("dqn", "dueling"):
        meta = _finished(transfer / f"left_{algo}_tl-straight_seed0")
        # The expert is the same algo's seed-0 run of the source task, from the paper_training directory.
        assert Path(meta["transfer"]["expert"]["path"]).parent.parent == training / f"straight_{algo}_scratch_seed0"
        assert meta["config"]["experiment"] == {"name": "paper_transfer", "scale": 0.001}
    arms = _runs(tiny_sweep / "tl_vs_scratch_scale0.001")
    assert arms == {f"left_dueling_scratch_seed{s}" for s in (0, 1)}  # the transfer arms are paper_transfer's


def test_sweep_jobs_run_in_parallel(tiny_sweep):
    spans = []
    for name in _runs(tiny_sweep / "paper_training_scale0.001"):  # one member per job: a job's span
        meta = _finished(tiny_sweep / "paper_training_scale0.001" / name)
        spans.append((datetime.fromisoformat(meta["started_at"]), datetime.fromisoformat(meta["finished_at"])))
    spans.sort()
    # With two jobs at a time, some run starts before the one started just before it has finished.
    assert any(later[0] < earlier[1] for earlier, later in itertools.pairwise(spans))


def test_rerun_of_a_finished_sweep_starts_no_training(tiny_sweep):
    training = tiny_sweep / "paper_training_scale0.001"
    before = {p: p.stat().st_mtime_ns for p in training.glob("*/episodes.csv")}
    out = sweep(tiny_sweep, "+experiment=paper_training", "task=left,straight", "algo=dqn,dueling", "train.seeds=[0]",
                *SERIAL)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.count("already finished") == 4 and "run_name=" not in out.stdout  # no advice for a rerun
    assert before == {p: p.stat().st_mtime_ns for p in training.glob("*/episodes.csv")}


def test_stopped_sweep_job_resumes(tmp_path):
    # A job stopped after its checkpoint at episode 2 (its run.json still says running), as a kill leaves it.
    runs = tmp_path / "runs"
    job_dir = runs / "paper_training_scale0.001"
    # the job's first part in this process (what is tested is the sweep that resumes it)
    out = train(job_dir, *TINY, *SCALE, *MEMBER_SCENES, "+experiment=paper_training", "task=right", "algo=dqn",
                "train.episodes=2", "train.seeds=[0]", tiny=False)
    assert out.returncode == 0, out.stderr[-2000:]
    run = job_dir / "right_dqn_scratch_seed0"
    meta = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({**meta, "status": "running"}))
    first_two = rows(run / "episodes.csv")
    out = sweep(runs, "+experiment=paper_training", "task=right", "algo=dqn", "train.seeds=[0]", *SERIAL)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "stopped at episode 2: resuming it" in out.stdout
    episodes = rows(run / "episodes.csv")
    assert len(episodes) == 4 and episodes[:2] == first_two
    assert _finished(run)["episodes"] == 4


def test_failed_job_does_not_stop_its_siblings(tmp_path):
    # No experts exist (nor the zoo's), so the transfer job fails; the from-scratch job beside it still finishes.
    out = sweep(tmp_path, "task=right", "algo=dqn", "transfer.source=null,straight", "transfer.zoo=false")
    assert out.returncode != 0
    assert "no finished dqn run of task 'straight'" in out.stderr
    _finished(tmp_path / "right_dqn_scratch_seed0")


def test_finished_run_with_other_budget_is_not_skipped_silently(tiny_sweep, tmp_path):
    runs = tmp_path / "runs"
    shutil.copytree(tiny_sweep / "paper_training_scale0.001", runs / "paper_training_scale0.001")
    out = sweep(runs, "+experiment=paper_training", "task=left", "algo=dqn", "train.seeds=[0]", "train.episodes=6",
                *SERIAL)
    assert out.returncode != 0
    assert "holds a finished run with another budget (train.episodes: " in out.stderr


def test_report_writes_every_figure_and_table(tiny_sweep, tmp_path):
    # in this process: the files are what is tested (test_report_on_a_missing_directory_is_one_line runs the command)
    report_main([str(tiny_sweep), "--out", str(tmp_path / "report"), "--window", "2"])
    report = tmp_path / "report"
    for stem in FIGURES:
        assert (report / f"{stem}.png").stat().st_size > 1000, stem
    final = pd.read_csv(report / "final_performance.csv")
    # tl_vs_scratch's seed-0 scratch arm repeats paper_training's run: counted once.
    scratch = final[(final.task == "left") & (final.algo == "dueling") & (final.arm == "scratch")]
    assert scratch.n_seeds.item() == 2 and scratch.seeds.item() == "0 1"
    metrics = pd.read_csv(report / "transfer_metrics.csv")
    pair = metrics[(metrics.algo == "dueling") & (metrics.source == "straight") & (metrics.target == "left")]
    assert len(pair) == 1 and pair.n_tl.item() == 2
    summary = (report / "summary.md").read_text()
    claims = pd.read_csv(report / "claims.csv")
    assert len(claims) == 10 and set(claims.verdict) <= {"supported", "not supported", "inconclusive"}
    for claim in claims.claim:
        assert claim in summary
    assert "Not drawn" not in summary


def test_report_replaces_an_earlier_report_only_with_overwrite(tiny_sweep, tmp_path, capsys):
    sweep_dir, report = tiny_sweep / "paper_training_scale0.001", tmp_path / "report"
    report_main([str(sweep_dir), "--out", str(report)])
    (report / "summary.md").write_text("edited by hand")
    with pytest.raises(SystemExit) as stop:
        report_main([str(sweep_dir), "--out", str(report)])
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and err.count("\n") == 0, err
    assert f"{report} holds a report (" in err and "pass --overwrite to replace it, or pick another --out" in err
    assert (report / "summary.md").read_text() == "edited by hand"
    (report / "fig10_success_heatmap.png").write_bytes(b"a figure these runs cannot draw")
    (report / "notes.md").write_text("a user's own file")
    report_main([str(sweep_dir), "--out", str(report), "--overwrite"])
    assert (report / "summary.md").read_text().startswith("#")
    assert not (report / "fig10_success_heatmap.png").exists()  # replaced whole, no stale figure left
    assert (report / "notes.md").read_text() == "a user's own file"  # only the report's own files are replaced
    (tmp_path / "afile").write_text("")
    with pytest.raises(SystemExit):
        report_main([str(sweep_dir), "--out", str(tmp_path / "afile")])
    assert "afile is a file, not a directory: pick another --out" in capsys.readouterr().err
    # a report's own folder as the root (results/paper rather than results/paper/runs): no second report inside it
    with pytest.raises(SystemExit) as stop:
        report_main([str(report)])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and f"error: {report} holds a report (summary.md, claims.csv): give the runs " \
        "directory under it" in err and not (report / "report").exists()


def test_report_logs_to_wandb_offline(tiny_sweep, tmp_path):
    out = cli("trl_torchrl.report", str(tiny_sweep / "paper_training_scale0.001"), "--out", str(tmp_path),
              "--wandb", "--mode", "offline")
    assert out.returncode == 0, out.stderr[-2000:]
    run_dirs = list((tmp_path / "wandb").glob("offline-run-*"))
    assert len(run_dirs) == 1
    images = list(run_dirs[0].glob("files/media/images/report/*.png"))
    assert len(images) == 4  # Figs. 5-7 and the profiles: the only ones a from-scratch sweep can draw
    assert list(run_dirs[0].glob("files/media/table/report/*.table.json"))


def test_report_on_a_missing_directory_is_one_line(tmp_path):
    out = cli("trl_torchrl.report", str(tmp_path / "nope"))
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "is not a directory" in out.stderr


def test_report_of_no_finished_run_is_one_line_and_writes_nothing(tmp_path, capsys):
    _written_run(tmp_path / "runs" / "left_dqn_scratch_seed0", 0)
    for argv, message in (([str(tmp_path / "empty")], f"no finished run under {tmp_path / 'empty'}: point"),
                          ([str(tmp_path / "runs"), "--experiments", "nope"],
                           "no finished run of experiment nope under")):
        (tmp_path / "empty").mkdir(exist_ok=True)
        with pytest.raises(SystemExit) as stop:
            report_main([*argv, "--out", str(tmp_path / "report")])
        err = capsys.readouterr().err.strip()
        assert stop.value.code == 2 and err.count("\n") == 0 and message in err, err
        assert not (tmp_path / "report").exists()
    assert "or check --experiments against their experiment.name" in err and "1 left out: " in err


@pytest.mark.parametrize("argv,message", [
    (["--task", "lefty"], "argument --task: invalid choice: 'lefty' (choose from 'left', 'straight', 'right')"),
    (["--algo", "duelling"], "argument --algo: invalid choice: 'duelling' (choose from 'dqn', 'dueling')"),
    (["--window", "-5"], "argument --window: '-5' is not a count: give a whole number >= 1"),
    (["--window", "0"], "argument --window: '0' is not a count"),
    (["--threshold", "5"], "argument --threshold: '5' is not a rate: give a number in [0, 1]"),
])
def test_report_figure_task_and_algo_are_checked(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:  # before any run is read: no "Not drawn" figures of a typo
        report_main([str(tmp_path), "--out", str(tmp_path / "report"), *argv])
    assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "report").exists()


def test_notebook_executes_on_the_sweep(tiny_sweep):
    path = REPO / "notebooks" / "paper_figures.ipynb"
    nb = nbformat.read(path, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), "strip outputs before committing"
    # relative, as README's `TRL_RUNS=runs/... jupyter lab` gives it: from the repository's root, not notebooks/
    os.environ["TRL_RUNS"], os.environ["TRL_WINDOW"] = os.path.relpath(tiny_sweep, REPO), "2"
    try:
        NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
                       ).execute()
    finally:
        del os.environ["TRL_RUNS"], os.environ["TRL_WINDOW"]
    images = [o for c in nb.cells for o in c.get("outputs", []) if "image/png" in o.get("data", {})]
    assert len(images) == len(FIGURES)


# -- statistics on known inputs ----------------------------------------------------------------------------------
def test_bootstrap_ci_covers_the_true_mean_at_its_level():
    rng = np.random.default_rng(0)
    covered = 0
    for trial in range(200):
        x = rng.normal(3.0, 1.0, 30)
        _, lo, hi = stats.bootstrap_ci(x, n_boot=1000, seed=trial)
        covered += lo <= 3.0 <= hi
    assert 0.88 <= covered / 200 <= 0.99


def test_bootstrap_ci_needs_two_values():
    assert stats.bootstrap_ci([0.4])[0] == 0.4 and np.isnan(stats.bootstrap_ci([0.4])[1])
    est, lo, hi = stats.diff_ci([1.0, 1.1, 0.9], [0.0, 0.1, -0.1])
    assert est == pytest.approx(1.0) and 0 < lo < est < hi


def test_iqm_drops_the_outer_quartiles():
    assert stats.iqm([1, 2, 3, 4, 100, -100, 2.5, 3.5]) == pytest.approx(np.mean([2, 2.5, 3, 3.5]))


def test_time_to_threshold_needs_a_full_window():
    x = [1.0] + [0.0] * 9 + [1.0] * 10
    # Episodes 11-14 are successes: the 5-episode average first reaches 0.8 at episode 14.
    assert stats.time_to_threshold(x, 0.8, window=5) == 14
    assert stats.time_to_threshold(x[:12], 0.8, window=5) is None
    assert stats.time_to_threshold([1.0] * 3, 0.5, window=5) is None


def test_smooth_and_band():
    assert stats.smooth([0, 2, 4, 6], 2).tolist() == [0, 1, 3, 5]
    mean, lo, hi = stats.curve_band([[0, 1, 2], [2, 3, 4, 5]])
    assert mean.tolist() == [1, 2, 3] and (lo <= mean).all() and (mean <= hi).all()
    assert np.isnan(stats.curve_band([[1, 2]])[1]).all()


def test_load_runs_keeps_the_largest_budget(tiny_sweep, tmp_path):
    runs_dir = tmp_path / "runs"
    src = tiny_sweep / "paper_training_scale0.001" / "left_dqn_scratch_seed0"
    for name, episodes in (("small", 4), ("large", 9)):
        shutil.copytree(src, runs_dir / name)
        meta = json.loads((runs_dir / name / "run.json").read_text())
        meta["config"]["train"]["episodes"] = episodes
        (runs_dir / name / "run.json").write_text(json.dumps(meta))
    runs, notes = load_runs(runs_dir)
    assert [r.path.name for r in runs] == ["large"]
    assert any("small" in n and "9 episodes" in n for n in notes)


def test_load_runs_keeps_only_the_experiments_asked_for(tiny_sweep):
    every, every_notes = load_runs(tiny_sweep)
    # tl_vs_scratch's scratch seed 0 is paper_training's seed 0 of the setting: counted once, the note says whence
    assert any("left_dueling_scratch_seed0: seed 0 of this setting is counted already (experiment "
               "paper_training), left out; where the two differ, name the experiments to count" in n
               for n in every_notes), every_notes
    runs, notes = load_runs(tiny_sweep, experiments=["paper_training"])
    assert {r.experiment for r in every} == {"paper_training", "paper_transfer", "tl_vs_scratch"}
    assert [r.path for r in runs] == [r.path for r in every if r.experiment == "paper_training"] and runs
    for name in ("paper_transfer", "tl_vs_scratch"):  # one note per experiment left out, with its count
        n = len(list(tiny_sweep.glob(f"{name}_scale*/*/run.json")))
        assert f"{n} runs of experiment {name} left out (not one of paper_training)" in notes
    _, notes = load_runs(tiny_sweep, experiments=["paper_training", "paper_transferx"])  # a typo is said, not lost
    assert f"none of the finished runs under {tiny_sweep} is of experiment paper_transferx" in notes


def test_load_runs_follows_linked_run_directories(tiny_sweep, tmp_path):
    # an arm comparison links runs of two sweeps into one directory instead of copying them
    arms = tmp_path / "arms"
    arms.mkdir()
    src = tiny_sweep / "paper_training_scale0.001"
    (arms / "a").symlink_to(src / "left_dqn_scratch_seed0", target_is_directory=True)
    (arms / "b").symlink_to(src / "left_dueling_scratch_seed0", target_is_directory=True)
    runs, _ = load_runs(arms)
    assert sorted(r.path.name for r in runs) == ["a", "b"]


def test_write_report_on_partial_runs_says_what_is_missing(tiny_sweep, tmp_path):
    report = write_report(tiny_sweep / "paper_training_scale0.001", tmp_path)
    assert set(report["figures"]) == {"fig05_return", "fig06_distance", "fig07_speed", "fig_profiles_iva"}
    summary = (tmp_path / "summary.md").read_text()
    assert summary.count("Not drawn: the runs hold no data for it.") == len(FIGURES) - 4


RECIPES = {"attention": {"algo": {"encoder": "attention", "bootstrap_timeouts": False}, "env": {"time_feature": True}},
           "paper": {"algo": {"encoder": "mlp", "bootstrap_timeouts": True}, "env": {"time_feature": False}}}


def _written_run(run_dir: Path, seed: int, status: str = "finished", task: str = "left", algo: str = "dqn",
                 source: str | None = None, success: float = 0.5, ret: float = 2.0, recipe: str | None = None,
                 episodes: int = 4, experiment: str = "paper_training", highway: float | None = None) -> None:
    """A run directory as the trainer leaves it, with made-up numbers: enough for the report, without training.
    `recipe` sets the config keys the recipe is read from; `highway` writes a highway-env cross-evaluation with
    that success (eval.json is then a batched-backend evaluation)."""
    run_dir.mkdir(parents=True)
    config = {"train": {"episodes": episodes}, "experiment": {"name": experiment}}
    for group, keys in RECIPES.get(recipe, {}).items():
        config[group] = dict(keys)
    meta = {"status": status, "task": task, "algo": algo, "seed": seed, "transfer": {"source": source},
            "config": config}
    (run_dir / "run.json").write_text(json.dumps(meta))
    n = np.arange(1, episodes + 1, dtype=float)
    pd.DataFrame({"episode": n.astype(int), "return": ret * n / episodes, "length": 5, "distance": 10.0,
                  "speed": 5.0, "crashed": (n == 1).astype(int), "arrived": (n > 1).astype(int),
                  "success": (n > 1).astype(int), "td_loss": np.where(n == 1, np.nan, 1 / n)}
                 ).to_csv(run_dir / "episodes.csv", index=False)
    final = {"episodes": 2, "success_rate": success, "collision_rate": 0.5, "no_collision_rate": 0.5,
             "arrival_rate": 0.5, "return": ret, "length": 5.0, "distance": 10.0, "speed": 5.0}
    if highway is not None:
        final["eval_backend"] = "batched"
        (run_dir / "eval_highway.json").write_text(json.dumps({**final, "success_rate": highway,
                                                               "eval_backend": "highway"}))
    (run_dir / "eval.json").write_text(json.dumps(final))


def test_written_report_names_paths_relative_to_the_working_directory(tmp_path, monkeypatch):
    sweep_dir = tmp_path / "runs" / "paper_training"
    _written_run(sweep_dir / "left_dqn_scratch_seed0", 0)
    _written_run(sweep_dir / "left_dqn_scratch_seed1", 1, status="running")
    monkeypatch.chdir(tmp_path)
    report = write_report(sweep_dir.absolute(), tmp_path / "report")
    assert len(report["runs"]) == 1
    summary = (tmp_path / "report" / "summary.md").read_text()
    assert "# Report: `runs/paper_training`" in summary
    assert "- runs/paper_training/left_dqn_scratch_seed1: not finished (running), skipped" in summary
    for written in (tmp_path / "report").iterdir():
        if written.suffix in (".md", ".csv"):
            assert str(tmp_path) not in written.read_text(), written.name
    # a directory outside the working directory is named as it was given
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    write_report(sweep_dir, tmp_path / "report2")
    assert f"# Report: `{sweep_dir}`" in (tmp_path / "report2" / "summary.md").read_text()


def test_transfer_figures_and_matrix_from_runs(tmp_path):
    runs_dir = tmp_path / "runs"
    for seed, success in ((0, 0.2), (1, 0.6)):
        for algo in ("dqn", "dueling"):
            _written_run(runs_dir / f"left_{algo}_tl-straight_seed{seed}", seed, algo=algo, source="straight",
                         success=success, ret=seed + 1.0)
            _written_run(runs_dir / f"left_{algo}_scratch_seed{seed}", seed, algo=algo)
    runs, _ = load_runs(runs_dir)
    matrix = transfer_matrix(runs, "dueling")
    assert matrix.index.tolist() == ["left"] and matrix.columns.tolist() == ["straight"]
    assert matrix.loc["left", "straight"] == pytest.approx(0.4)  # mean over the two seeds
    assert transfer_matrix([r for r in runs if r.source is None], "dueling").empty
    built = build_figures(runs, window=2)
    assert {"fig08_09_transfer_return", "fig10_success_heatmap", "fig10_no_collision_heatmap"} <= set(built)
    bars = built["fig08_09_transfer_return"].axes[0]
    assert sorted(round(p.get_height(), 6) for p in bars.patches) == [1.5, 1.5]  # mean return of seeds 0 and 1
    assert len(bars.collections) == 2 + 2  # a CI per bar (two seeds), a from-scratch tick per bar


def test_bootstrap_draws_from_a_given_generator_in_turn():
    x, y = np.arange(10.0), np.arange(5.0, 15.0)
    rng = np.random.default_rng(7)
    first, second = stats.bootstrap_ci(x, 200, seed=rng), stats.diff_ci(y, x, 200, seed=rng)
    again = np.random.default_rng(7)
    boot = x[again.integers(0, 10, (200, 10))].mean(1)
    assert first[1:] == tuple(np.percentile(boot, [2.5, 97.5]))  # exactly the 2.5 and 97.5 percentiles
    diff = y[again.integers(0, 10, (200, 10))].mean(1) - x[again.integers(0, 10, (200, 10))].mean(1)
    assert second == (5.0, *np.percentile(diff, [2.5, 97.5]))
    assert stats.bootstrap_ci(x, 200, seed=3) == stats.bootstrap_ci(x, 200, seed=3)  # an int: the same each call


# -- rliable's aggregates, stratified bootstrap and power on known inputs ----------------------------------------
def test_probability_of_improvement_known_values():
    assert stats.probability_of_improvement([([2, 3, 4], [0, 1, 1.5])]) == (1.0, 1.0, 1.0)  # separated
    assert stats.probability_of_improvement([([0, 1, 1.5], [2, 3, 4])])[0] == 0.0
    assert stats.probability_of_improvement([([1, 2, 3], [1, 2, 3])])[0] == pytest.approx(0.5)  # identical
    assert stats.probability_of_improvement([([1, 2], [1, 1])])[0] == pytest.approx(0.75)  # ties count 1/2
    # averaged over tasks, each task weighing the same whatever its seeds
    assert stats.probability_of_improvement([([2, 3], [0, 1]), ([0, 1, 0], [5, 6])])[0] == pytest.approx(0.5)


def test_probability_of_improvement_is_the_mann_whitney_probability_with_a_ci():
    rng = np.random.default_rng(1)
    a, b = rng.normal(0.5, 1, 10), rng.normal(0, 1, 12)
    est, lo, hi = stats.probability_of_improvement([(a, b)], n_boot=2000)
    u = scipy_stats.mannwhitneyu(a, b).statistic
    assert est == pytest.approx(u / (a.size * b.size))
    assert 0 <= lo < est < hi <= 1


def test_iqm_ci_resamples_within_tasks():
    # Within each task every seed scores the same, so a stratified resample always draws the same scores; a
    # bootstrap pooling the tasks' runs would mix them and give an interval.
    est, lo, hi = stats.iqm_ci([[0.0] * 4, [1.0] * 4])
    assert est == lo == hi == 0.5
    per_task = [[0.1, 0.4, 0.5, 0.9], [0.3, 0.6, 0.7, 0.8, 1.0]]
    est, lo, hi = stats.iqm_ci(per_task, n_boot=2000)
    assert est == pytest.approx(scipy_stats.trim_mean(np.concatenate(per_task), 0.25)) and lo < est < hi
    assert np.isnan(stats.iqm_ci([[0.5, 0.6], [0.7]])[1])  # a task with one seed: no interval


def test_performance_profile_counts_runs_above_tau_per_task():
    taus = np.array([0.0, 0.3, 0.5, 1.0])
    est, lo, hi = stats.performance_profile([[0.2, 0.4, 0.6, 0.8], [0.9, 0.9]], taus, n_boot=500)
    assert est.tolist() == pytest.approx([1.0, (0.75 + 1) / 2, (0.5 + 1) / 2, 0.0])
    assert (lo <= est).all() and (est <= hi).all() and (np.diff(est) <= 0).all()
    assert (lo[[0, 3]] == est[[0, 3]]).all()  # every resample has every run above 0 and none above 1


def test_min_detectable_difference_has_its_power():
    a, b = [0.0, 1.0] * 5, [0.5, 1.5] * 5
    sd = np.std(a, ddof=1)
    z = scipy_stats.norm.ppf(0.975) + scipy_stats.norm.ppf(0.8)
    assert stats.min_detectable_difference([(a, b)]) == pytest.approx(z * sd * np.sqrt(0.2))
    # two tasks of the same spread: the mean over tasks halves the variance
    assert stats.min_detectable_difference([(a, b), (a, b)]) == pytest.approx(z * sd * np.sqrt(0.1))
    assert np.isnan(stats.min_detectable_difference([([0.1], [0.2, 0.3])]))
    # at a true difference of the MDD, a two-sided test at 0.05 rejects in about 80% of studies of 10 vs 10 seeds
    rng = np.random.default_rng(0)
    mdd = z * np.sqrt(0.2)  # the MDD at sd 1
    x, y = rng.normal(mdd, 1, (4000, 10)), rng.normal(0, 1, (4000, 10))
    rejected = scipy_stats.ttest_ind(x, y, axis=1).pvalue < 0.05
    assert 0.74 <= rejected.mean() <= 0.84


def test_recipe_is_read_from_the_config():
    assert recipe_of(RECIPES["attention"]) == "attention" and recipe_of(RECIPES["paper"]) == "paper"
    assert recipe_of({"algo": {"encoder": "attention", "bootstrap_timeouts": True}, "env": {"time_feature": True}}
                     ) == "custom"
    assert recipe_of({}) == "custom"


def test_runs_with_an_averaged_or_a_wider_view_are_not_pooled_with_the_recipe_s_own(tmp_path):
    variants = {"plain": {}, "average": {"algo": {"average": 0.9995}},
                "velocity_change": {"env": {"velocity_change": True}}, "v2": {"env": {"version": "v2"}}}
    for name, extra in variants.items():
        for seed in (0, 1):
            run_dir = tmp_path / name / f"left_dqn_scratch_seed{seed}"
            _written_run(run_dir, seed, recipe="attention")
            meta = json.loads((run_dir / "run.json").read_text())
            for group, keys in extra.items():
                meta["config"][group].update(keys)
            (run_dir / "run.json").write_text(json.dumps(meta))
    runs, _ = load_runs(tmp_path)
    assert Counter(r.recipe for r in runs) == {"attention": 2, "attention+average": 2,
                                                "attention+velocity_change": 2, "attention-v2": 2}


def _study(root: Path, seeds: int = 4, gap: float = 0.2, paper_gap: float = -0.2, offset: float = 0.0,
           tasks: tuple[str, ...] = ("left", "straight", "right"), ivc_episodes: int = 60) -> None:
    """IV.A runs of both recipes on `tasks` (dueling ahead of DQN by `gap` in the default recipe, by `paper_gap`
    in the paper's) with highway cross-evaluations `offset` above the batched success, and IV.C's left-turn arms at
    a budget of their own, shorter than IV.A's and longer than the jumpstart's first 50 episodes."""
    for recipe, exp, up in (("attention", "paper_training", gap), ("paper", "paper_training_mlp", paper_gap)):
        for task in tasks:
            for algo in ("dqn", "dueling"):
                for seed in range(seeds):
                    success = 0.5 + 0.01 * seed + (up if algo == "dueling" and task != "right" else 0)
                    _written_run(root / exp / f"{task}_{algo}_scratch_seed{seed}", seed, task=task, algo=algo,
                                 success=success, recipe=recipe, episodes=80, experiment=exp,
                                 highway=success + offset + 0.001 * seed)
    for arm, source in (("scratch", None), ("tl-straight", "straight")):
        for seed in range(seeds):
            _written_run(root / "tl_vs_scratch" / f"left_dueling_{arm}_seed{seed}", seed, task="left", algo="dueling",
                         source=source, ret=3.0 if source else 1.0, recipe="attention", episodes=ivc_episodes,
                         experiment="tl_vs_scratch")


def test_recipes_and_budgets_never_pool(tmp_path):
    _study(tmp_path)
    runs, notes = load_runs(tmp_path)
    assert not notes and len(runs) == 2 * 3 * 2 * 4 + 2 * 4
    final = final_performance(runs)
    left = final[(final.task == "left") & (final.algo == "dueling") & (final.arm == "scratch")]
    # one row per recipe at the IV.A budget, one for tl_vs_scratch's shorter baseline
    assert sorted(zip(left.recipe, left.budget, left.n_seeds)) == [
        ("attention", "60 episodes", 4), ("attention", "80 episodes", 4), ("paper", "80 episodes", 4)]
    assert (left.success_rate_iqm_lo <= left.success_rate_iqm).all()
    iqm = aggregate_iqm(runs)
    row = iqm[(iqm.recipe == "attention") & (iqm.algo == "dueling") & (iqm.budget == "80 episodes")]
    assert row.tasks.item() == "left right straight" and row.n_runs.item() == 12


def test_claims_compare_within_a_recipe_with_p_of_improvement(tmp_path):
    _study(tmp_path, gap=0.2, paper_gap=-0.2)
    claims, comparisons = check_all(load_runs(tmp_path)[0])
    beats = {c.recipe: c for c in claims if c.claim.startswith("Dueling DQN beats DQN")}
    # separated samples: P(A > B) = 1 for the default recipe, 0 for the paper's, whose runs get their own row
    assert beats["attention"].verdict == "supported" and beats["attention"].p_improvement.startswith("1.00 [1.00")
    assert beats["paper"].verdict == "not supported" and beats["paper"].p_improvement.startswith("0.00")
    alike = [c for c in claims if c.claim.startswith("Dueling DQN and DQN do alike")]
    assert [c.verdict for c in alike] == ["supported", "supported"]  # identical samples
    assert len([c for c in claims if c.recipe == "paper"]) == 2  # the IV.A claims its runs bear on
    row = comparisons[(comparisons.recipe == "attention") & (comparisons.strata == "left, straight")]
    assert row.p_improvement.item() == 1.0 and row["diff"].item() == pytest.approx(0.2)
    assert row.mdd.item() > 0 and "detectable" in beats["attention"].evidence
    # IV.C's arms at their own budget: the jumpstart compares with the 60-episode baseline, not IV.A's runs
    jump = next(c for c in claims if c.claim.startswith("Transfer raises early reward"))
    # mean return of the first 50 episodes, 25.5 / 60 x 3.0 with transfer against 25.5 / 60 x 1.0
    assert jump.verdict == "supported" and "seeds 4/4" in jump.evidence and "+0.85" in jump.evidence


def test_a_claim_is_judged_on_all_it_names(tmp_path):
    """A claim on two tasks with runs of one, or a jumpstart of runs no longer than its first 50 episodes, is
    inconclusive, saying what it needs (a 40-episode quick look would make the jumpstart its mean return)."""
    _study(tmp_path, tasks=("left",), ivc_episodes=40)
    claims, comparisons = check_all(load_runs(tmp_path)[0])
    beats = next(c for c in claims if c.claim.startswith("Dueling DQN beats DQN") and c.recipe == "attention")
    assert beats.verdict == "inconclusive" and beats.evidence.startswith(
        "straight: needs from-scratch runs of both algos (compared on left alone; per task: left +0.20")
    assert (comparisons.strata == "left").sum() >= 1 and not (comparisons.strata == "left, straight").any()
    jump = next(c for c in claims if c.claim.startswith("Transfer raises early reward"))
    assert jump.verdict == "inconclusive" and "of more than 50 episodes" in jump.evidence
    cumulative = next(c for c in claims if c.claim.startswith("Transfer raises the cumulative reward on the left"))
    assert cumulative.verdict == "supported"  # the mean return over the whole run needs no window


def test_claims_are_inconclusive_on_ties_and_few_seeds(tmp_path):
    _study(tmp_path / "tie", gap=0.0)
    claims, _ = check_all(load_runs(tmp_path / "tie")[0])
    assert next(c for c in claims if c.claim.startswith("Dueling DQN beats")).verdict == "inconclusive"
    _study(tmp_path / "few", seeds=2)
    claims, comparisons = check_all(load_runs(tmp_path / "few")[0])
    assert next(c for c in claims if c.claim.startswith("Dueling DQN beats")).verdict == "inconclusive"
    assert comparisons.p_improvement_lo.isna().all()


def test_scene_network_ci_covers_what_shared_scene_luck_hides():
    # Both backends alike; each scene is easy or hard for every network at once. Fixed scene sets then shift every
    # network's difference together: an interval over networks alone misses 0 often, one over scenes too does not.
    rng = np.random.default_rng(0)

    def scene_set(n):
        easy = rng.random(n) < 0.8
        return np.where(easy, 0.95, 0.2)

    covered = {"scenes": 0, "networks": 0}
    for _ in range(60):
        q_h, q_b = scene_set(50), scene_set(200)
        cells_h = [(rng.random((5, 50)) < q_h).astype(float) for _ in range(2)]
        cells_b = [(rng.random((5, 200)) < q_b).astype(float) for _ in range(2)]
        _, lo, hi = stats.scene_network_diff_ci(cells_h, cells_b, n_boot=500, seed=rng)
        covered["scenes"] += lo <= 0 <= hi
        diffs = [h.mean(1) - b.mean(1) for h, b in zip(cells_h, cells_b)]
        _, lo, hi = stats.stratified_ci(diffs, lambda *d: np.concatenate(d, axis=-1).mean(-1), n_boot=500, seed=rng)
        covered["networks"] += lo <= 0 <= hi
    assert covered["scenes"] >= 51 and covered["networks"] <= 40, covered  # 95% nominal: 57 of 60


def test_crosseval_pairs_each_seed_across_backends(tmp_path):
    _study(tmp_path / "close", offset=0.01)
    cross = crosseval(load_runs(tmp_path / "close")[0])
    pooled = cross[cross.task == "all"]  # one pooled row per recipe
    assert len(cross) == 2 * 3 * 2 + 2 and len(pooled) == 2 and (pooled.n_seeds == 24).all()
    # highway - batched is 0.01 + 0.001 * seed on every cell
    assert cross["diff"].to_numpy() == pytest.approx(0.0115) and cross.within_tolerance.all()
    _study(tmp_path / "far", offset=0.05)
    cross = crosseval(load_runs(tmp_path / "far")[0])
    assert not cross.within_tolerance.any()


def test_summary_has_a_section_per_part_of_the_study(tmp_path, monkeypatch):
    _study(tmp_path / "runs", offset=0.05)
    monkeypatch.chdir(tmp_path)
    write_report(Path("runs"), tmp_path / "report", window=2)
    summary = (tmp_path / "report" / "summary.md").read_text()
    headings = [line for line in summary.splitlines() if line.startswith("## ")]
    assert headings == ["## The paper's claims", "## IV.A: training from scratch",
                        "## IV.B: evaluation of transferred knowledge", "## IV.C: estimation of TL effectiveness",
                        "## Cross-evaluation: the batched backend against highway-env"]
    assert "| P(A > B) |" in summary and "does not stay within +-0.03" in summary
    assert str(tmp_path) not in summary
    for name in ("iqm", "probability_of_improvement", "crosseval", "claims"):
        assert not pd.read_csv(tmp_path / "report" / f"{name}.csv").empty, name
    assert (tmp_path / "report" / "fig_profiles_iva.png").stat().st_size > 1000


def test_crosseval_resamples_scenes_only_where_every_run_has_the_same_scene_sets():
    from types import SimpleNamespace

    rng = np.random.default_rng(0)
    runs = [SimpleNamespace(source=None, recipe="attention", task=t, algo="dueling", budget="4000 episodes", seed=s,
                            eval={"success_rate": 0.8, "episodes": 20, "eval_backend": "batched"},
                            crosseval={"success_rate": 0.7, "episodes": 10,
                                       "scene_success": (rng.random(10) < 0.7).astype(int).tolist(),
                                       "batched_scene_success": (rng.random(20) < 0.8).astype(int).tolist()})
            for t in ("left", "right") for s in range(3)]
    pooled = crosseval(runs).iloc[-1]
    assert pooled["resampled"] == "scenes and seeds" and pooled["diff_lo"] < pooled["diff"] < pooled["diff_hi"]
    assert pooled["batched_success"] == np.mean([r.crosseval["batched_scene_success"] for r in runs])
    # another recipe's runs, cross-evaluated on fewer scenes, are pooled apart and leave these alone
    other = [SimpleNamespace(**{**vars(r), "recipe": "paper", "crosseval": {**r.crosseval, "episodes": 5,
                                                                             "scene_success": r.crosseval[
                                                                                 "scene_success"][:5]}})
             for r in runs[:3]]
    both = crosseval(runs + other).set_index(["recipe", "task"])
    assert both.loc[("attention", "all"), "diff_lo"] == pooled["diff_lo"]
    assert both.loc[("paper", "all"), "resampled"] == "scenes and seeds"
    runs[0].crosseval["scene_success"] = runs[0].crosseval["scene_success"][:5]  # another scene set
    assert crosseval(runs).iloc[-1]["resampled"] == "seeds"


def test_a_curve_shorter_than_its_window_says_so(tmp_path):
    from trl_torchrl.report import figures

    _study(tmp_path)  # IV.A runs of 80 episodes, under the 100-episode window of Figs. 5-7
    fig = figures.training_curves(load_runs(tmp_path)[0], "return", "return")
    assert [ax.get_title() for ax in fig.axes] == [f"{t} (runs of 80 episodes: averaged since the first)"
                                                   for t in ("left", "straight", "right")]
