"""`benchmarks/imitation.py`: the planner that labels only the live scenes drives as `oracle.py`'s planner does on
all of them, every label is one of a live state's, and a fit learns labels it can; `--refit --holdout R` fits
without round R and scores the fit on it."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

REPO = Path(__file__).resolve().parents[1]


def test_planner_labels_on_live_scenes_drive_as_the_oracle(monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))  # scripts, imported as the script imports its directory
    from imitation import fit, gather
    from oracle import run

    from trl_torchrl.envs import make_env
    from trl_torchrl.evaluation import EVAL_SEED
    from trl_torchrl.modules import make_greedy_policy, make_qnet

    torch.set_num_threads(1)
    n, wait = 12, 2
    env = make_env("left", seed=EVAL_SEED, backend="batched", batch_size=n, time_feature=True)
    student = make_greedy_policy(make_qnet("dueling", (15, 6), 3, [16], "attention", 16, 2), env.action_spec_unbatched)
    observations, labels, success = gather(env, student, True, wait, 1)
    reference = run("left", n, wait, m=1)
    assert success.int().tolist() == reference["scene_success"]  # scene by scene
    assert observations.shape[1:] == (15, 6) and len(observations) == len(labels)
    assert len(labels) > n and set(labels.tolist()) <= {0, 1, 2}
    # the planner that knows only what the observation holds drives as oracle.py's does too (and, on these scenes,
    # otherwise than the one that knows the drivers' targets)
    env_observed = make_env("left", seed=EVAL_SEED, backend="batched", batch_size=n, time_feature=True)
    _, _, success = gather(env_observed, student, True, wait, 1, observed=True, targets="spawn")
    env_observed.close()
    assert success.int().tolist() == run("left", n, wait, m=1, observation={}, targets="spawn")["scene_success"]
    assert success.int().tolist() != reference["scene_success"]
    # the privileged rows change nothing the planner does, and line up with the observation's rows
    env_priv = make_env("left", seed=EVAL_SEED, backend="batched", batch_size=n, time_feature=True)
    rows = []
    observed_priv, labels_priv, success = gather(env_priv, student, True, wait, 1, privileged=rows)
    env_priv.close()
    rows = torch.cat(rows)
    assert torch.equal(labels_priv, labels) and success.int().tolist() == reference["scene_success"]
    assert rows.shape == (len(labels), 15, 11) and torch.equal(observed_priv, observations)
    now_is_observed = (rows[..., :6] == observations).flatten(1).all(1)  # but where vehicles left or spawned
    assert now_is_observed.float().mean() > 0.5 and not now_is_observed.all()
    assert torch.equal(rows[..., 6:9].sum(-1), rows[..., 0])  # one turn for each row that holds a vehicle
    assert (rows[:, 0, 6:9] == torch.tensor([0.0, 1.0, 0.0])).all()  # the ego's own row: it turns left
    # a second draw of the futures labels the same states; the clairvoyant planner (m = 0) has none to draw
    env_twice = make_env("left", seed=EVAL_SEED, backend="batched", batch_size=n, time_feature=True)
    _, twice, success_twice = gather(env_twice, student, True, wait, 1, draws=2)
    assert torch.equal(twice[:, 0], labels) and success_twice.int().tolist() == reference["scene_success"]
    assert not torch.equal(twice[:, 1], labels)  # one future per plan: the draws differ somewhere
    _, exact, _ = gather(env_twice, student, True, wait, 0, draws=2)
    env_twice.close()
    assert torch.equal(exact[:, 0], exact[:, 1])
    # the student driving; the fit learns a target that is a function of the observation
    observations, labels, _ = gather(env, student, False, wait, 1)
    env.close()
    qnet = student[0]
    torch.manual_seed(0)
    target = (observations[:, 0, 1] > observations[:, 0, 1].median()).long() * 2
    accuracy = fit(qnet, observations, target, 200, 64, 1e-2, torch.Generator().manual_seed(0))
    assert accuracy > 0.9


def test_refit_holds_a_round_out_and_scores_the_fit_on_it(monkeypatch, tmp_path, bad_input):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    import imitation

    from trl_torchrl.envs import make_env
    from trl_torchrl.evaluation import EVAL_SEED
    from trl_torchrl.modules import make_qnet

    torch.set_num_threads(1)
    env = make_env("left", seed=EVAL_SEED, backend="batched", batch_size=4, time_feature=True)
    qnet = make_qnet("dueling", (15, 6), 3, [16], "attention", 16, 2)
    g = torch.Generator().manual_seed(0)
    obs, label = torch.rand(60, 15, 6, generator=g), torch.randint(0, 3, (60,), generator=g)
    rounds = torch.arange(60) % 3
    torch.save({"observation": obs, "label": label, "round": rounds}, tmp_path / "states.pt")
    args = argparse.Namespace(refit=str(tmp_path / "states.pt"), holdout=2, fit_rounds=None, epochs=2, batch=16,
                              lr=1e-3, set=[], eval_episodes=4, task="left", input="observation")
    imitation.refit(args, [qnet], env, torch.Generator().manual_seed(0), tmp_path / "left.json")
    row = json.loads((tmp_path / "left.json").read_text())
    assert row["states_total"] == 40 and row["holdout_states"] == 20  # round 2 left out of the fit
    assert row["train_accuracy"] == imitation.accuracy(qnet, obs[rounds != 2], label[rounds != 2])
    assert row["holdout_accuracy"] == imitation.accuracy(qnet, obs[rounds == 2], label[rounds == 2])
    confusion = torch.tensor(row["holdout_confusion"])  # [label][action]: its diagonal is the accuracy
    assert confusion.sum(1).tolist() == torch.bincount(label[rounds == 2], minlength=3).tolist()  # 20 states
    assert confusion.diag().sum() / 20 == pytest.approx(row["holdout_accuracy"])
    args.fit_rounds = 1  # round 0 only: a point of the learning curve over the data
    imitation.refit(args, [qnet], env, torch.Generator().manual_seed(0), tmp_path / "first.json")
    assert json.loads((tmp_path / "first.json").read_text())["states_total"] == 20
    args.holdout, args.fit_rounds = 0, 1  # round 0 held out, and only round 0 to fit: nothing left
    with bad_input("no states left to fit"):
        imitation.refit(args, [qnet], env, torch.Generator().manual_seed(0), tmp_path / "none.json")
    args.holdout, args.fit_rounds = 2, None  # --members 2: each student scored, and their ensemble in its place
    other = make_qnet("dueling", (15, 6), 3, [16], "attention", 16, 2)
    imitation.refit(args, [qnet, other], env, torch.Generator().manual_seed(0), tmp_path / "two.json")
    row = json.loads((tmp_path / "two.json").read_text())
    held = rounds == 2
    assert row["member_holdout_accuracy"] == [imitation.accuracy(q, obs[held], label[held]) for q in (qnet, other)]
    with torch.no_grad():
        vote = sum(q(TensorDict(observation=obs[held], batch_size=[20]))["action_value"].softmax(-1)
                   for q in (qnet, other)).argmax(-1)
    assert row["holdout_accuracy"] == float((vote == label[held]).float().mean())
    args.input = "privileged"  # these states were saved without the privileged rows
    with bad_input("holds no privileged rows: gather it with --privileged --states"):
        imitation.refit(args, [qnet], env, torch.Generator().manual_seed(0), tmp_path / "priv.json")
    privileged = torch.rand(60, 15, 11, generator=g)
    torch.save({"observation": obs, "label": label, "round": rounds, "privileged": privileged}, tmp_path / "states.pt")
    wide = make_qnet("dueling", (15, 11), 3, [16], "attention", 16, 2)
    imitation.refit(args, [wide], env, torch.Generator().manual_seed(0), tmp_path / "priv.json")
    row = json.loads((tmp_path / "priv.json").read_text())
    assert row["holdout_accuracy"] == imitation.accuracy(wide, privileged[rounds == 2], label[rounds == 2])
    assert "eval_success" not in row  # scored on the states, not driven: its env cannot show those columns
    args.input, args.holdout = "observation", 3
    with bad_input("has no round 3: its rounds are 0-2"):
        imitation.refit(args, [qnet], env, torch.Generator().manual_seed(0), tmp_path / "again.json")
    env.close()
    # misuse is a one-line error before anything is built
    for argv in (["--holdout", "1"], ["--fit-rounds", "2"], ["--members", "2"], ["--repeat", "--refit", "x.pt"],
                 ["--privileged"], ["--privileged", "--refit", "x.pt"], ["--input", "now"],
                 ["--input", "now", "--refit", "x.pt", "--score", "y.pt"]):
        monkeypatch.setattr(sys, "argv", ["imitation.py", *argv, "--out", str(tmp_path)])
        with pytest.raises(SystemExit) as err:
            imitation.main()
        assert err.value.code == 2


def test_label_fit_trees_learn_a_function_of_the_observation_and_drive(monkeypatch, tmp_path, bad_input):
    """`label_fit.py`: the trees fit labels that a coordinate decides, score them on the held-out round, and drive
    the evaluation scenes with actions the env takes; without LightGBM, one line names the extra."""
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    import label_fit

    g = torch.Generator().manual_seed(0)
    obs = torch.rand(300, 15, 6, generator=g)
    label = (obs[:, 0, 1] > 0.5).long() * 2  # brake or accelerate, decided by one coordinate
    torch.save({"observation": obs, "label": label, "round": torch.arange(300) % 3}, tmp_path / "states.pt")
    argv = ["label_fit.py", "--states", str(tmp_path / "states.pt"), "--task", "left", "--holdout", "2",
            "--rounds", "5,20", "--param", "num_leaves=7", "--eval-episodes", "4", "--out", str(tmp_path / "out")]
    monkeypatch.setattr(sys, "argv", argv)
    try:
        import lightgbm  # noqa: F401
    except (ImportError, OSError):
        with bad_input(r"pip install -e '\.\[bench\]'"):
            label_fit.main()
        return
    label_fit.main()
    row = json.loads((tmp_path / "out" / "left.json").read_text())
    assert row["states_total"] == 200 and row["holdout_states"] == 100  # round 2 left out of the fit
    assert [a["boosting_rounds"] for a in row["accuracy"]] == [5, 20]
    assert row["accuracy"][-1]["holdout_accuracy"] > 0.95
    assert 0 <= row["eval_success"] <= 1 and row["eval_success"] + row["eval_collision"] + row["eval_timeout"] == 1
    with bad_input("exists: pass --overwrite"):  # nothing written is overwritten
        label_fit.main()
    monkeypatch.setattr(sys, "argv", ["label_fit.py", "--summary", "--out", str(tmp_path)])
    label_fit.main()  # the one fit under tmp_path (out/left.json), as a row of summary.md, and fit.png
    assert "| out | trees {'num_leaves': 7" in (tmp_path / "summary.md").read_text()
    assert (tmp_path / "fit.png").stat().st_size > 0
    for bad in (["--holdout", "7"], ["--rounds", "ten"]):  # usage errors (the last of an option counts)
        monkeypatch.setattr(sys, "argv", [*argv, *bad, "--overwrite"])
        with pytest.raises(SystemExit) as err:
            label_fit.main()
        assert err.value.code == 2
