"""The run directory's policy and names (runs.py), in-process."""

from __future__ import annotations

import pytest

from trl_torchrl.config import ConfigError
from trl_torchrl.runs import RunDir, differing_settings, job_run_name, member_run_name, plan


def test_resume_without_a_checkpoint_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="drop train.resume"):
        plan(RunDir(tmp_path / "nothing_here"), {}, resume=True, in_sweep=False)


def test_an_empty_directory_starts_and_a_used_one_is_refused(tmp_path):
    assert plan(RunDir(tmp_path / "new"), {}, resume=False, in_sweep=False).action == "start"
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "episodes.csv").write_text("episode\n")
    with pytest.raises(ConfigError, match="train.resume=true"):
        plan(RunDir(tmp_path / "used"), {}, resume=False, in_sweep=False)
    assert plan(RunDir(tmp_path / "used"), {}, resume=False, in_sweep=True).action == "start"  # sweeps restart it


def test_names_of_single_runs_jobs_and_members():
    assert job_run_name("", "left", "dueling", None, None, "scratch", 3) == "left_dueling_scratch_seed3"
    assert job_run_name("", "left", "dqn", "straight", None, "expert", 0, [0, 1, 2]) == "left_dqn_tl-straight-init_seeds0-2"
    assert member_run_name("", "left", "dqn", "straight", None, "scratch", 2) == "left_dqn_tl-straight_seed2"
    assert member_run_name("mine", "left", "dqn", None, None, "scratch", 2) == "mine_seed2"
    # intersection-v2 runs are named apart from the paper's v0
    assert job_run_name("", "left", "dqn", None, None, "scratch", 1, None, "v2") == "left-v2_dqn_scratch_seed1"
    assert member_run_name("", "right", "dqn", None, None, "scratch", 2, "v2") == "right-v2_dqn_scratch_seed2"


def test_settings_that_make_another_run():
    saved = {"seed": 0, "algo": {"lr": 1e-3, "compile": True}, "train": {"episodes": 10, "seeds": [0, 1]}}
    now = {"seed": 0, "algo": {"lr": 1e-3, "compile": False}, "train": {"episodes": 10, "seeds": None}}
    assert differing_settings(saved, now) == []  # how it was run (compiled, which members) is not the run
    assert differing_settings(saved, {**now, "seed": 1}) == ["seed"]
    assert differing_settings(saved, {**now, "train": {"episodes": 20}}) == ["train"]
    assert differing_settings(saved, {**now, "train": {"episodes": 20}}, budget=False) == []
