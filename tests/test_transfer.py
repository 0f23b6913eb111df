"""Transfer through the CLI: expert lookup, the three rules in a real run, weight reuse, errors, the matrix."""

from __future__ import annotations

import json
import shutil

import pytest
import torch
from conftest import REPO, rows, train
from hydra import compose, initialize_config_dir

from trl_torchrl.apps import evaluate
from trl_torchrl.checkpoint import sha256


def test_transfer_run_uses_the_expert_and_records_it(expert_runs, tmp_path):
    runs = tmp_path / "runs"
    shutil.copytree(expert_runs, runs)
    # highway-env, one worker: the 8 steps of the schedule are the first episodes' 8 decisions
    out = train(runs, "task=left", "transfer.source=straight", "transfer.steps=8", "transfer.beta0=1.0",
                "env.backend=highway")
    assert out.returncode == 0, out.stderr
    run = runs / "left_dueling_tl-straight_seed0"
    episodes = rows(run / "episodes.csv")
    assert float(episodes[0]["frac_expert"]) > 0.5 and float(episodes[0]["p_expert"]) > 0
    assert float(episodes[-1]["p_expert"]) == 0.0  # past T_tran the expert is silent
    meta = json.loads((run / "run.json").read_text())
    best = runs / "straight_dueling_scratch_seed0" / "checkpoints" / "best.pt"
    assert meta["transfer"]["expert"]["path"] == str(best.resolve())
    assert f"the expert of task 'straight' is {best}" in out.stdout  # said, as the zoo's fallback is
    assert meta["transfer"]["expert"]["sha256"] == sha256(best)
    last = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    assert set(last["exploration"]) == {"t"}  # the expert's weights are referenced, not saved again
    assert last["expert"]["sha256"] == sha256(best)


def test_transfer_resume_keeps_the_schedule(expert_runs, tmp_path):
    runs = tmp_path / "runs"
    shutil.copytree(expert_runs, runs)
    # highway-env, one worker: the resumed run replays the scenes it would have had
    common = ["task=left", "transfer.source=straight", "transfer.steps=40", "train.eval_every=0",
              "train.checkpoint_every=2", "env.backend=highway"]
    assert train(runs, "run_name=full", *common).returncode == 0
    assert train(runs, "run_name=split", *common, "train.episodes=2").returncode == 0
    out = train(runs, "run_name=split", *common, "train.resume=true")
    assert out.returncode == 0, out.stderr
    assert rows(runs / "split" / "episodes.csv") == rows(runs / "full" / "episodes.csv")


def test_missing_source_prints_the_command_that_trains_it(expert_runs):
    out = train(expert_runs, "task=left", "transfer.source=right", "transfer.zoo=false", "run_name=nope")
    assert out.returncode == 2
    assert "train the expert there first (`python -m trl_torchrl.train task=right algo=dueling" in out.stderr
    assert not (expert_runs / "nope").exists() or not (expert_runs / "nope" / "episodes.csv").exists()


def test_incompatible_expert_fails_before_training(expert_runs, tmp_path):
    assert train(tmp_path, "task=straight", "env.action=meta", "train.episodes=1").returncode == 0
    meta_expert = tmp_path / "straight_dueling_scratch_seed0" / "checkpoints" / "best.pt"
    out = train(tmp_path, "task=left", f"transfer.checkpoint={meta_expert}", "run_name=mismatch")
    assert out.returncode == 2 and "does not fit the target env (action: expert meta vs target accel)" in out.stderr
    assert not (tmp_path / "mismatch" / "episodes.csv").exists()
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"\x00" * 10)
    out = train(tmp_path, "task=left", f"transfer.checkpoint={corrupt}", "run_name=corrupt")
    assert out.returncode == 2 and "is corrupt or not a torch file" in out.stderr


def test_a_checkpoint_of_another_task_than_the_source_is_refused(expert_runs, tmp_path):
    from trl_torchrl.runs import find_expert

    expert = find_expert(expert_runs, "straight", "dueling")
    out = train(tmp_path, "task=left", "transfer.source=right", f"transfer.checkpoint={expert}", "run_name=mislabel")
    assert out.returncode == 2, out.stderr[-2000:]
    assert (f"transfer.checkpoint {expert} is an expert of task 'straight', not transfer.source=right: drop "
            "transfer.source") in out.stderr
    assert not (tmp_path / "mislabel" / "episodes.csv").exists()


def test_init_expert_copies_the_expert_weights(expert_runs):
    from trl_torchrl.train import build_env, build_expert, build_policy

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=[f"runs_dir={expert_runs}", "task=left", "transfer.source=straight",
                                           "transfer.init=expert", "transfer.beta0=0"])
    env = build_env(cfg, 0, 1)
    expert, record = build_expert(cfg, env, torch.device("cpu"))
    qnet, _, exploration, _ = build_policy(cfg, env, expert, record, torch.device("cpu"))
    for (k, a), (_, b) in zip(qnet.state_dict().items(), expert[0].state_dict().items()):
        assert torch.equal(a, b), k
    assert exploration.p_expert == 0.0  # beta0 = 0 with init=expert: plain fine-tuning


def test_an_experts_dir_beside_a_checkpoint_is_said_to_be_unused(expert_runs, capsys):
    from trl_torchrl.train import build_env, build_expert

    best = expert_runs / "straight_dueling_scratch_seed0" / "checkpoints" / "best.pt"
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["task=left", f"transfer.checkpoint={best}",
                                           f"transfer.experts_dir={expert_runs}"])
    expert, record = build_expert(cfg, build_env(cfg, 0, 1), torch.device("cpu"))
    assert record["task"] == "straight"
    assert (f"the expert is transfer.checkpoint={best}; transfer.experts_dir={expert_runs}, where transfer.source "
            "is looked up, is not used") in capsys.readouterr().out


def test_evaluate_builds_the_matrix(expert_runs, tmp_path, capsys):
    runs = tmp_path / "runs"
    shutil.copytree(expert_runs, runs)
    assert train(runs, "task=right", "transfer.source=straight", "train.episodes=2").returncode == 0
    # in this process: the command's output files are what is tested, not its process start
    evaluate.main(["--matrix", str(runs), "--episodes", "2", "--out", str(tmp_path / "m")])
    cells = json.loads((tmp_path / "m" / "matrix.json").read_text())
    zero = [c for c in cells if c["mode"] == "zero_shot"]
    assert {(c["algo"], c["task"]) for c in zero} == {(a, t) for a in ("dqn", "dueling")
                                                     for t in ("left", "straight", "right")}
    assert [(c["source"], c["task"]) for c in cells if c["mode"] == "transfer"] == [("straight", "right")]
    for name in ("matrix.csv", "heatmap_no_collision_rate_zero_shot.png", "heatmap_success_rate_transfer.png",
                 "returns_zero_shot.png", "returns_transfer.png"):
        assert (tmp_path / "m" / name).stat().st_size > 0, name
    best = sorted(expert_runs.glob("straight_*/checkpoints/best.pt"))
    capsys.readouterr()
    evaluate.main(["--checkpoint", *map(str, best), "--tasks", "left", "--episodes", "1", "--out", str(tmp_path / "c")])
    progress = capsys.readouterr().err.splitlines()  # one line per cell as it finishes
    assert [line.split("]")[0] for line in progress] == ["[1/2", "[2/2"] and "on left: success" in progress[0]
    assert len(json.loads((tmp_path / "c" / "evaluation.json").read_text())) == 2
    with pytest.raises(SystemExit) as bad:
        evaluate.main(["--checkpoint", str(tmp_path / "none.pt"), "--out", str(tmp_path / "x")])
    assert bad.value.code == 2 and "no checkpoint at" in capsys.readouterr().err
    with pytest.raises(SystemExit) as bad:  # best.pt of a run without algo.average: its qnet is the online network
        evaluate.main(["--checkpoint", str(best[0]), "--online", "--tasks", "left", "--out", str(tmp_path / "x")])
    assert bad.value.code == 2 and "drop --online" in capsys.readouterr().err
    with pytest.raises(SystemExit) as bad:
        evaluate.main(["--zoo", "--online"])
    assert bad.value.code == 2 and "give --checkpoint" in capsys.readouterr().err


def test_lookup_skips_transfer_trained_runs(expert_runs, tmp_path):
    from trl_torchrl.runs import find_expert

    runs = tmp_path / "runs"
    shutil.copytree(expert_runs, runs)
    assert train(runs, "task=straight", "transfer.checkpoint=" + str(find_expert(runs, "straight", "dqn")),
                 "algo=dueling", "train.episodes=1").returncode == 0  # a newer straight run, but transfer-trained
    assert (find_expert(runs, "straight", "dueling")
            == runs / "straight_dueling_scratch_seed0" / "checkpoints" / "best.pt")


def test_recipes_train_and_weights_are_reused_only_by_the_same_network(expert_runs, tmp_path):
    # the experts are of the default recipe (ego attention, the clock); the paper's recipe trains an MLP on 15 x 5
    paper = train(tmp_path, "task=left", "recipe=paper", "run_name=paper")
    assert paper.returncode == 0, paper.stderr[-2000:]
    assert float(rows(tmp_path / "paper" / "episodes.csv")[-1]["td_loss"]) > 0
    assert torch.load(tmp_path / "paper" / "checkpoints/best.pt", weights_only=False)["specs"]["observation_shape"] \
        == [15, 5]
    common = ["task=left", "algo.encoder=mlp", "transfer.source=straight", f"transfer.experts_dir={expert_runs}"]
    guided = train(tmp_path, *common, "run_name=guided")  # an attention expert guides an MLP student
    assert guided.returncode == 0, guided.stderr[-2000:]
    reuse = train(tmp_path, *common, "transfer.init=expert", "run_name=reuse")
    assert reuse.returncode != 0 and "transfer.init=expert needs the same network" in reuse.stderr
    assert "algo.encoder: expert attention vs student mlp; set algo.encoder=attention (the expert's)" in reuse.stderr
    assert not (tmp_path / "reuse" / "episodes.csv").exists()
    mismatch = train(tmp_path, "task=left", "recipe=paper", "transfer.source=straight",
                     f"transfer.experts_dir={expert_runs}", "run_name=mismatch")
    assert mismatch.returncode != 0 and "does not fit the target env" in mismatch.stderr


def test_an_expert_acts_on_a_batch_of_scenes(expert_runs):
    """A checkpoint loaded against a batched-backend env acts in every scene (evaluation, fidelity, transfer)."""
    from trl_torchrl.envs import make_env
    from trl_torchrl.transfer import load_expert

    env = make_env("left", seed=0, backend="batched", batch_size=4, time_feature=True)  # the default recipe's
    path = expert_runs / "straight_dueling_scratch_seed0" / "checkpoints" / "last.pt"
    policy, record = load_expert(path, env, "accel", torch.device("cpu"))
    td = env.rollout(3, policy, break_when_any_done=False)
    assert td["action"].shape[:2] == (4, 3) and record["task"] == "straight"
    assert env.action_spec_unbatched.is_in(td["action"][0, 0])


def test_warm_start_checks_every_key_of_the_network_shape():
    from omegaconf import OmegaConf

    from trl_torchrl.builders import check_init
    from trl_torchrl.config import Config
    from trl_torchrl.modules import net_config
    from trl_torchrl.runs import ExpertError

    student = OmegaConf.structured(Config)
    student.algo.encoder = "attention"
    old_expert = {"name": "dueling", "num_cells": [128, 128], "encoder": "attention"}  # before embed, fourier, ...
    check_init(student, object(), net_config(old_expert))  # an older checkpoint's defaults are today's
    student.algo.fourier = 4
    with pytest.raises(ExpertError, match=r"algo.fourier: expert 0 vs student 4; set algo.fourier=0 \(the expert's\)"):
        check_init(student, object(), net_config(old_expert))
