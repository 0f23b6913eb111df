"""The run directory's policy and names (runs.py), in-process."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from trl_torchrl.config import ConfigError
from trl_torchrl.runs import RunDir, differing_settings, job_run_name, plan, run_name


def test_resume_without_a_checkpoint_is_refused_outside_a_sweep(tmp_path):
    with pytest.raises(ConfigError, match="drop train.resume"):
        plan(RunDir(tmp_path / "nothing_here"), {}, resume=True, in_sweep=False)
    # a sweep that continues its runs and adds new seeds: the new ones start
    assert plan(RunDir(tmp_path / "nothing_here"), {}, resume=True, in_sweep=True).action == "start"


def test_an_empty_directory_starts_and_a_used_one_is_refused(tmp_path):
    assert plan(RunDir(tmp_path / "new"), {}, resume=False, in_sweep=False).action == "start"
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "episodes.csv").write_text("episode\n")
    with pytest.raises(ConfigError, match="train.resume=true"):
        plan(RunDir(tmp_path / "used"), {}, resume=False, in_sweep=False)
    assert plan(RunDir(tmp_path / "used"), {}, resume=False, in_sweep=True).action == "start"  # sweeps restart it
    # the fix that error names: stopped before its first checkpoint, the run starts again (it was refused too)
    assert plan(RunDir(tmp_path / "used"), {}, resume=True, in_sweep=False).action == "start"


def test_names_of_single_runs_jobs_and_members():
    def cfg(name="", task="left", algo="dqn", source=None, init="scratch", seed=0, seeds=None, version="v0"):
        return OmegaConf.create({"run_name": name, "task": {"name": task}, "algo": {"name": algo}, "seed": seed,
                                 "transfer": {"source": source, "checkpoint": None, "init": init},
                                 "train": {"seeds": seeds}, "env": {"version": version}})

    assert job_run_name(cfg(algo="dueling", seed=3)) == "left_dueling_scratch_seed3"
    assert job_run_name(cfg(source="straight", init="expert", seeds=[0, 1, 2])) == "left_dqn_tl-straight-init_seeds0-2"
    assert run_name(cfg(source="straight"), seed=2) == "left_dqn_tl-straight_seed2"  # a member
    assert run_name(cfg("mine"), seed=2) == "mine_seed2" and job_run_name(cfg("mine", seeds=[0, 1])) == "mine_seeds0-1"
    # intersection-v2 runs are named apart from the paper's v0
    assert job_run_name(cfg(seed=1, version="v2")) == "left-v2_dqn_scratch_seed1"
    assert run_name(cfg(task="right", version="v2"), seed=2) == "right-v2_dqn_scratch_seed2"


def test_settings_that_make_another_run():
    saved = {"seed": 0, "algo": {"lr": 1e-3, "compile": True}, "train": {"episodes": 10, "seeds": [0, 1]}}
    now = {"seed": 0, "algo": {"lr": 1e-3, "compile": False}, "train": {"episodes": 10, "seeds": None}}
    assert differing_settings(saved, now) == []  # how it was run (compiled, which members) is not the run
    assert differing_settings(saved, {**now, "seed": 1}) == ["seed: 0 in the run, 1 now"]
    assert differing_settings(saved, {**now, "train": {"episodes": 20}}) == ["train.episodes: 10 in the run, 20 now"]
    assert differing_settings(saved, {**now, "train": {"episodes": 20}}, budget=False) == []
    # a setting the saved run predates stands for its default: the default is the same run, another value is not
    assert differing_settings(saved, {**now, "algo": {**now["algo"], "n_steps": 1}}) == []
    assert differing_settings(saved, {**now, "algo": {**now["algo"], "n_steps": 3}}) == [
        "algo.n_steps: 1 in the run, 3 now"]


def test_a_stop_between_the_members_checkpoint_writes_resumes_them_together(tmp_path, capsys):
    from trl_torchrl import checkpoint
    from trl_torchrl.config import ConfigError
    from trl_torchrl.runs import common_resume_point, write_group

    runs = [RunDir(tmp_path / f"m{k}") for k in range(3)]

    def at(frames):
        return {"counters": {"frames": frames}}

    def loaded():
        return [checkpoint.load(r.last) for r in runs]

    write_group(runs, [at(64)] * 3)
    assert [c["counters"]["frames"] for c in loaded()] == [64] * 3
    assert not any(r.last_next.exists() for r in runs)
    # stopped during the renames: m0 has the new point in last.pt, m1 and m2 still in last.next.pt
    checkpoint.save(runs[0].last, at(128))
    for r in runs[1:]:
        checkpoint.save(r.last_next, at(128))
    assert [c["counters"]["frames"] for c in common_resume_point(runs, loaded())] == [128] * 3
    assert "all 3 resume from step 128" in capsys.readouterr().out
    assert not any(r.last_next.exists() for r in runs)
    assert [c["counters"]["frames"] for c in loaded()] == [128] * 3  # the cut renames are done
    # stopped during the first phase: only m0 wrote the next point; all go on from the last one they share
    checkpoint.save(runs[0].last_next, at(192))
    assert [c["counters"]["frames"] for c in common_resume_point(runs, loaded())] == [128] * 3
    assert not runs[0].last_next.exists()
    checkpoint.save(runs[2].last, at(192))  # no point in common: one line naming the fix
    with pytest.raises(ConfigError, match="resume each group of seeds with its own train.seeds"):
        common_resume_point(runs, loaded())


@pytest.mark.parametrize("was", ["OTHER", "SAME", None])
def test_resuming_on_other_cpu_kernels_says_it_will_not_replay(tmp_path, capsys, monkeypatch, was):
    import json

    import torch
    from omegaconf import OmegaConf

    from trl_torchrl import checkpoint, runs

    monkeypatch.setattr(runs, "_kernels_warned", set())

    run = RunDir(tmp_path / "stopped")
    run.path.mkdir()
    config = {"seed": 0, "task": {"name": "left"}}
    now = torch.backends.cpu.get_cpu_capability()
    platform = {None: {}, "SAME": {"cpu_capability": now}}.get(was, {"cpu_capability": was})
    (run.path / "run.json").write_text(json.dumps({"status": "running", "config": config, "platform": platform}))
    checkpoint.save(run.last, {"config": config, "counters": {"episodes": 3}})
    assert plan(run, config, resume=True, in_sweep=False).action == "resume"
    err = capsys.readouterr().err
    if was != "OTHER":  # the same kernels, or a run from before the record (nothing known): nothing said
        assert err == ""
    else:
        assert err.count("\n") == 1 and f"OTHER kernels and resumes with {now}" in err
        assert "ATEN_CPU_CAPABILITY=other" in err
        plan(run, config, resume=True, in_sweep=False)  # the next member of the same process: said once
        assert capsys.readouterr().err == ""
    # run.json keeps the platform the run started on, and names the one it resumed on
    meta = {"config": config, "platform": {"cpu_capability": now}}
    run.start(OmegaConf.create(config), meta, keep_episodes=3).close()
    saved = json.loads((run.path / "run.json").read_text())
    if was == "OTHER":
        assert saved["platform"] == {"cpu_capability": "OTHER"} and saved["platform_resumed"] == {"cpu_capability": now}
    else:
        assert saved["platform"] == {"cpu_capability": now} and "platform_resumed" not in saved


def test_the_expert_lookup_prefers_the_students_network_then_its_seed_then_the_newest(tmp_path):
    import json

    from trl_torchrl.runs import find_expert

    attention = {"name": "dueling", "encoder": "attention", "num_cells": [128, 128]}
    clock = {"version": "v0", "time_feature": True}
    student = {"algo": attention, "env": clock}

    def expert(name, seed, finished_at, algo_cfg, env_cfg):
        d = tmp_path / name
        (d / "checkpoints").mkdir(parents=True)
        (d / "checkpoints" / "best.pt").write_bytes(b"")
        (d / "run.json").write_text(json.dumps({
            "status": "finished", "task": "left", "algo": "dueling", "seed": seed, "transfer": {"source": None},
            "finished_at": finished_at, "config": {"algo": algo_cfg, "env": env_cfg}}))
        return d / "checkpoints" / "best.pt"

    expert("mlp_seed1", 1, "2026-12-03", {"name": "dueling", "encoder": "mlp"}, {"version": "v0"})  # never chosen
    no_clock = expert("att_noclock_seed1", 1, "2026-12-04", attention, {"version": "v0"})
    alike_other_seed = expert("att_seed2", 2, "2026-12-01", attention, clock)
    assert find_expert(tmp_path, "left", "dueling", 1) == no_clock  # no student given: the seed, then the newest
    assert find_expert(tmp_path, "left", "dueling", 1, like=student) == alike_other_seed
    alike_same_seed = expert("att_seed1", 1, "2026-12-02", attention, clock)
    assert find_expert(tmp_path, "left", "dueling", 1, like=student) == alike_same_seed
    newest = expert("att_seed5", 5, "2026-12-05", attention, clock)
    assert find_expert(tmp_path, "left", "dueling", 7, like=student) == newest


def test_a_finished_run_asked_for_another_budget_names_resume(tmp_path):
    import json

    run = RunDir(tmp_path / "finished")
    run.path.mkdir()
    config = {"seed": 0, "task": {"name": "left"}, "train": {"episodes": 20, "frames": 0}, "algo": {"lr": 0.0005}}
    (run.path / "run.json").write_text(json.dumps({"status": "finished", "config": config, "episodes": 20}))
    with pytest.raises(ConfigError, match=r"another budget \(train.episodes: 20 in the run, 40 now\): pass train"):
        plan(run, {**config, "train": {"episodes": 40, "frames": 0}}, resume=False, in_sweep=False)
    with pytest.raises(ConfigError, match=r"trained past this budget \(train.episodes: 20 in the run, 10 now\): use "
                                          "run_name"):  # a smaller budget: resuming would only skip it
        plan(run, {**config, "train": {"episodes": 10, "frames": 0}}, resume=False, in_sweep=False)
    with pytest.raises(ConfigError, match=r"other settings \(algo.lr: 0.0005 in the run, 0.001 now; train.episodes: "
                       r"20 in the run, 40 now\): use run_name"):  # more than the budget
        plan(run, {**config, "train": {"episodes": 40, "frames": 0}, "algo": {"lr": 0.001}}, resume=False,
             in_sweep=True)


def test_a_finished_run_asked_to_resume_with_other_settings_is_refused_not_skipped(tmp_path):
    import json

    run = RunDir(tmp_path / "finished")
    run.path.mkdir()
    run.last.parent.mkdir()
    run.last.write_bytes(b"")  # refused before the checkpoint is read
    config = {"seed": 0, "task": {"name": "left"}, "train": {"episodes": 20, "frames": 0}, "algo": {"lr": 0.0005}}
    (run.path / "run.json").write_text(json.dumps({"status": "finished", "config": config, "episodes": 20}))
    (run.path / "eval.json").write_text(json.dumps({"success_rate": 0.5}))
    assert plan(run, config, resume=True, in_sweep=False).eval == {"success_rate": 0.5}
    with pytest.raises(ConfigError, match=r"other settings \(algo.lr: 0.0005 in the run, 0.001 now\): use run_name"):
        plan(run, {**config, "algo": {"lr": 0.001}}, resume=True, in_sweep=False)
