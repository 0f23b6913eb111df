"""`python -m trl_torchrl.reproduce`'s steps over runs: the highway-env cross-evaluation and the study's summaries."""

from __future__ import annotations

import argparse
import os
import shutil

import pandas as pd
import pytest
from conftest import train

from trl_torchrl import zoo
from trl_torchrl.apps import count_list, non_negative_int, positive_int, reproduce, seed_list
from trl_torchrl.report import load_runs
from trl_torchrl.runs import CROSSEVAL_FILE, finished_runs, read_crosseval


def study(expert_runs, tmp_path):
    """The tiny expert runs laid out as a study's IV.A directory."""
    root = tmp_path / "paper"
    shutil.copytree(expert_runs, root / "paper_training")
    return root


def test_crosseval_writes_highway_evals_once(expert_runs, tmp_path, capsys):
    root = study(expert_runs, tmp_path)
    written = reproduce.crosseval(root, 1.0, seeds=[0], episodes=2, batched_episodes=6, jobs=2)
    assert len(written) == 2  # the dueling and the dqn run, seed 0
    for run_dir, _ in finished_runs(root):
        ev = read_crosseval(run_dir)
        assert ev["eval_backend"] == "highway" and ev["episodes"] == 2 and 0 <= ev["success_rate"] <= 1
        assert len(ev["scene_success"]) == 2 and sum(ev["scene_success"]) / 2 == ev["success_rate"]
        assert len(ev["batched_scene_success"]) == 6
    assert "highway success" in capsys.readouterr().out
    assert reproduce.crosseval(root, 1.0, seeds=[0], episodes=2) == []  # already there: kept, and said so
    assert f"2 of 2 runs already hold {CROSSEVAL_FILE}, kept" in capsys.readouterr().out
    assert reproduce.crosseval(root, 1.0, seeds=[1], episodes=2) == []  # no run of seed 1


def test_summaries_rebuild_the_report_without_checkpoints(expert_runs, tmp_path):
    root = study(expert_runs, tmp_path)
    (next(iter(finished_runs(root)))[0] / CROSSEVAL_FILE).write_text('{"success_rate": 1.0}')
    assert reproduce.copy_summaries(root, tmp_path / "summaries") == 2
    assert not list((tmp_path / "summaries").rglob("*.pt"))
    assert len(list((tmp_path / "summaries").rglob(CROSSEVAL_FILE))) == 1
    full, _ = load_runs(root)
    summary, _ = load_runs(tmp_path / "summaries")
    assert [r.setting for r in summary] == [r.setting for r in full]
    for a, b in zip(full, summary):
        pd.testing.assert_frame_equal(a.episodes, b.episodes, rtol=1e-5)  # six significant digits kept
        assert a.eval == b.eval


def test_the_summaries_stage_copies_without_a_report(expert_runs, tmp_path, capsys):
    root = study(expert_runs, tmp_path)
    reproduce.main(["--runs-dir", str(tmp_path), "--out", str(tmp_path / "out"), "--stages", "summaries"])
    assert "2 runs' summaries" in capsys.readouterr().out
    assert len(finished_runs(tmp_path / "out" / "runs")) == len(finished_runs(root)) == 2
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["runs"]  # no summary.md, no figures


def test_the_report_stage_says_when_it_replaces_a_report(tmp_path, capsys):
    out = train(tmp_path / "paper" / "paper_training", "task=straight", "experiment.name=paper_training")
    assert out.returncode == 0, out.stderr
    argv = ["--runs-dir", str(tmp_path), "--out", str(tmp_path / "out"), "--stages", "report"]
    reproduce.main(argv)
    assert "replaced" not in capsys.readouterr().out
    reproduce.main(argv)  # rebuilding the study's report is the stage's job: said, not refused
    assert f"summary.md -> {tmp_path / 'out'} (the report there replaced)" in capsys.readouterr().out
    assert (tmp_path / "out" / "summary.md").exists()


@pytest.mark.parametrize("stage", ["summaries", "report"])
def test_a_study_with_no_finished_runs_is_a_one_line_error(stage, tmp_path, bad_input):
    with bad_input(rf"^error: no finished runs under {tmp_path}/paper\b.*: run the training stages first, "
                   "or point --runs-dir and --scale at the study's runs$"):
        reproduce.main(["--runs-dir", str(tmp_path), "--out", str(tmp_path / "out"), "--stages", stage])
    assert not finished_runs(tmp_path / "out")


def test_a_dry_run_says_what_each_stage_would_do_and_does_nothing(expert_runs, tmp_path, capsys):
    root = study(expert_runs, tmp_path)
    reproduce.main(["--dry-run", "--runs-dir", str(tmp_path), "--out", str(tmp_path / "out"), "--stages",
                    "crosseval", "report", "--crosseval-seeds", "0"])
    out = capsys.readouterr().out
    assert f"would cross-evaluate the IV.A runs of seeds 0 under {root} on 400 highway-env and 2000 batched scenes " \
           "each (2 there now, 0 of them already cross-evaluated and kept)" in out
    assert f"would copy the summaries of the finished runs under {root} to {tmp_path / 'out' / 'runs'} and write " \
           f"the report into {tmp_path / 'out'}" in out
    assert not (tmp_path / "out").exists() and all(read_crosseval(d) is None for d, _ in finished_runs(root))


def test_crosseval_of_no_iva_run_is_a_one_line_error(expert_runs, tmp_path, bad_input):
    with bad_input(rf"^error: no finished IV.A run of seeds 0,1,2 under {tmp_path}/paper: run the iva stage first"):
        reproduce.main(["--runs-dir", str(tmp_path), "--stages", "crosseval"])  # nothing there
    study(expert_runs, tmp_path)
    with bad_input(r"^error: no finished IV.A run of seeds 3,4 under .* \(it holds seeds 0\): run the iva stage"):
        reproduce.main(["--runs-dir", str(tmp_path), "--stages", "crosseval", "--crosseval-seeds", "3,4"])


def test_a_study_whose_runs_belong_to_no_study_experiment_is_a_one_line_error(expert_runs, tmp_path, bad_input):
    shutil.copytree(expert_runs, tmp_path / "paper" / "elsewhere")  # finished runs of no experiment of the study
    with bad_input(r"^error: no finished run of experiments paper_training, .* left out: .*: run the training "
                   "stages first, or point --runs-dir and --scale at the study's runs$"):
        reproduce.main(["--runs-dir", str(tmp_path), "--out", str(tmp_path / "out"), "--stages", "report"])


@pytest.mark.parametrize("scale", ["nan", "inf", "-1"])
def test_a_scale_that_is_no_positive_number_is_refused(scale, capsys):
    with pytest.raises(SystemExit) as stop:
        reproduce.main(["--dry-run", "--scale", scale, "--stages", "iva"])
    assert stop.value.code == 2 and "--scale a finite number" in capsys.readouterr().err


def test_what_would_fail_late_is_refused_before_the_first_stage(tmp_path, capsys):
    (tmp_path / "report.md").write_text("")
    for argv, message in ((["--seeds", "5,6", "--stages", "iva", "crosseval", "--runs-dir", str(tmp_path)],
                           "--crosseval-seeds 0,1,2: neither among the --seeds the iva stage trains (5,6) nor finished "
                           f"under {tmp_path / 'paper'}: pass --crosseval-seeds some of those"),
                          (["--seeds", "1,2", "--crosseval-seeds", "2,9", "--runs-dir", str(tmp_path)],
                           "--crosseval-seeds 9: neither among"),
                          (["--out", str(tmp_path / "report.md")], f"--out {tmp_path / 'report.md'} is a file: give "
                           "a directory")):
        with pytest.raises(SystemExit) as stop:
            reproduce.main(["--dry-run", *argv])
        err = capsys.readouterr()
        assert stop.value.code == 2 and message in err.err and "== iva" not in err.out
    reproduce.main(["--dry-run", "--seeds", "5,6", "--crosseval-seeds", "5", "--stages", "iva", "crosseval",
                    "--runs-dir", str(tmp_path)])


def test_crosseval_seeds_an_earlier_iva_stage_finished_are_accepted(expert_runs, tmp_path, capsys):
    root = study(expert_runs, tmp_path)
    seeds = sorted({m["seed"] for _, m in reproduce.iva_runs(root, 1.0)})
    reproduce.main(["--dry-run", "--seeds", "99", "--crosseval-seeds", ",".join(map(str, seeds)), "--stages", "iva",
                    "crosseval", "--runs-dir", str(tmp_path)])
    assert f"would cross-evaluate the IV.A runs of seeds {','.join(map(str, seeds))}" in capsys.readouterr().out


def test_stages_are_hydra_multiruns_written_apart_when_scaled(capsys):
    reproduce.main(["--dry-run", "--scale", "0.05", "--seeds", "0-2", "--stages", "iva", "ivb", "--jobs", "1"])
    out = capsys.readouterr().out
    assert ("python -m trl_torchrl.train -m +experiment=paper_training runs_dir=runs/paper_scale0.05 "
            "experiment.scale=0.05 'train.seeds=[0,1,2]'") in out  # a command to paste into a shell
    assert "+experiment=paper_transfer" in out and "tl_vs_scratch" not in out
    assert reproduce.study_dirs(reproduce.Path("runs"), None, 1.0) == (reproduce.Path("runs/paper"),
                                                                      reproduce.Path("results/paper"))


def test_compacted_csv_is_rewritten_only_when_its_rows_change(tmp_path):
    src, dest = tmp_path / "episodes.csv", tmp_path / "episodes.csv.gz"
    src.write_text("episode,return\n1,0.123456789\n")
    reproduce.compact_csv(src, dest)
    first = dest.read_bytes()
    assert pd.read_csv(dest)["return"].tolist() == [0.123457]
    os.utime(dest, (0, 0))
    reproduce.compact_csv(src, dest)
    assert dest.read_bytes() == first and dest.stat().st_mtime == 0  # the same rows: the file is not written
    src.write_text("episode,return\n1,0.5\n")
    reproduce.compact_csv(src, dest)
    assert pd.read_csv(dest)["return"].tolist() == [0.5]
    dest.write_bytes(b"not gzip")  # a broken copy is written again, not an error
    reproduce.compact_csv(src, dest)
    assert pd.read_csv(dest)["return"].tolist() == [0.5]


def test_publish_zoo_at_a_quick_look_scale_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(reproduce, "publish_zoo", lambda *a: pytest.fail("the zoo was published"))
    index = (zoo.ZOO_DIR / zoo.INDEX).read_bytes()
    for argv in (["--dry-run"], ["--stages", "summaries", "--runs-dir", str(tmp_path), "--out", str(tmp_path / "out")]):
        with pytest.raises(SystemExit) as exit_:
            reproduce.main(["--scale", "0.05", "--publish-zoo", *argv])
        assert exit_.value.code == 2
        assert "--publish-zoo replaces the shipped agents (trl_torchrl/zoo) with the study's: it takes the paper's " \
               "budgets, --scale 1 (got 0.05)" in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and (zoo.ZOO_DIR / zoo.INDEX).read_bytes() == index
    reproduce.main(["--publish-zoo", "--dry-run", "--stages", "iva"])  # the paper's scale: allowed (a dry run)


def test_seed_list_reads_ranges_and_lists():
    assert seed_list("0-2") == [0, 1, 2]
    assert seed_list("3,5") == [3, 5] and seed_list("4") == [4]
    for bad in ("5-3", "a", "0,,1", "-1", ""):  # an empty or reversed range is a usage error, not zero seeds
        with pytest.raises(argparse.ArgumentTypeError, match="names no seeds"):
            seed_list(bad)
    with pytest.raises(SystemExit) as exit_:
        reproduce.main(["--seeds", "9-0", "--dry-run"])
    assert exit_.value.code == 2


def test_count_types_refuse_what_is_not_a_count():
    assert positive_int("3") == 3 and non_negative_int("0") == 0 and count_list("1,64") == [1, 64]
    for parse, bad in ((positive_int, "0"), (positive_int, "2.5"), (non_negative_int, "-1"), (count_list, "1,,2")):
        with pytest.raises(argparse.ArgumentTypeError, match="give a whole number >= "):
            parse(bad)
