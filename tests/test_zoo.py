"""The zoo: publishing a run's network, the expert lookup's fallback to it, and `evaluate --zoo`."""

from __future__ import annotations

import json

import pytest
from conftest import train

from trl_torchrl import checkpoint, zoo
from trl_torchrl.apps import evaluate
from trl_torchrl.runs import finished_runs

EVAL = {"success_rate": 0.5, "collision_rate": 0.5, "return": 1.0, "episodes": 2, "eval_backend": "batched"}


@pytest.fixture
def tiny_zoo(expert_runs, tmp_path, monkeypatch):
    """The dueling expert of `straight` published into a zoo of its own, which the package then uses."""
    run_dir = next(d for d, m in finished_runs(expert_runs) if (m["task"], m["algo"]) == ("straight", "dueling"))
    monkeypatch.setattr(zoo, "ZOO_DIR", tmp_path / "zoo")
    zoo.publish(run_dir, EVAL)
    return tmp_path / "zoo"


def test_publish_keeps_the_network_and_lists_it(tiny_zoo, expert_runs):
    (entry,) = zoo.entries()
    assert entry["file"] == "straight_dueling_attention.pt" and entry["eval"] == EVAL and entry["seed"] == 0
    shipped = checkpoint.load(tiny_zoo / entry["file"])
    assert set(shipped) - {"format"} == {"config", "specs", "qnet", "eval"}  # no replay, optimizer or counters
    assert (tiny_zoo / entry["file"]).stat().st_size < 1_000_000
    assert zoo.lookup("straight", "dueling", "attention") == (tiny_zoo / entry["file"], entry)
    assert zoo.lookup("straight", "dqn", "attention") is None and zoo.lookup("straight", "dueling", "paper") is None


def test_republishing_replaces_the_entry(tiny_zoo, expert_runs):
    run_dir = next(d for d, m in finished_runs(expert_runs) if m["algo"] == "dueling")
    zoo.publish(run_dir, {**EVAL, "success_rate": 0.75})
    assert [e["eval"]["success_rate"] for e in zoo.entries()] == [0.75]


def test_transfer_falls_back_to_the_zoo_and_says_so(tiny_zoo, tmp_path):
    out = train(tmp_path / "fresh", "task=left", "transfer.source=straight")
    assert out.returncode == 0, out.stderr
    assert "the expert is the zoo's straight_dueling_attention.pt" in out.stdout
    (run_dir, meta), = finished_runs(tmp_path / "fresh")
    assert meta["transfer"]["expert"]["path"] == str((tiny_zoo / "straight_dueling_attention.pt").resolve())


def test_no_fallback_without_a_zoo_agent_or_with_a_named_experts_dir(tiny_zoo, expert_runs, tmp_path):
    out = train(tmp_path / "fresh", "task=left", "algo=dqn", "transfer.source=straight")  # the zoo has no dqn
    assert out.returncode == 2 and "no finished dqn run of task 'straight'" in out.stderr
    out = train(tmp_path / "fresh", "task=left", "transfer.source=straight", f"transfer.experts_dir={tmp_path}/none")
    assert out.returncode == 2 and out.stderr.strip() == (f"error: transfer.experts_dir={tmp_path}/none is not a "
                                                          "directory: check the path, or leave it unset to look "
                                                          "under runs_dir")
    assert "zoo" not in out.stdout
    (tmp_path / "empty").mkdir()
    out = train(tmp_path / "fresh", "task=left", "transfer.source=straight", f"transfer.experts_dir={tmp_path}/empty")
    assert out.returncode == 2 and "no finished dueling run of task 'straight'" in out.stderr
    assert "zoo" not in out.stdout
    out = train(tmp_path / "fresh", "task=left", "transfer.source=straight", "transfer.zoo=false")
    assert out.returncode == 2 and "no finished dueling run of task 'straight'" in out.stderr
    # the zoo's agents drove intersection-v0: a v2 student gets none of them
    out = train(tmp_path / "fresh", "task=left", "transfer.source=straight", "env.version=v2")
    assert out.returncode == 2 and "no finished dueling run of task 'straight' (v2)" in out.stderr


def test_evaluate_zoo_lists_and_evaluates(tiny_zoo, tmp_path, capsys):
    evaluate.main(["--zoo", "--backend", "batched", "--episodes", "3", "--out", str(tmp_path / "out")])
    (cell,) = json.loads((tmp_path / "out" / "zoo.json").read_text())
    assert cell["checkpoint"] == "straight_dueling_attention.pt" and cell["episodes"] == 3
    assert cell["listed_success_rate"] == 0.5 and 0 <= cell["success_rate"] <= 1
    (line,) = [r for r in capsys.readouterr().out.splitlines() if "->" in r]  # the checkpoint names the cell
    assert line.split()[:5] == ["zoo", "dueling", "straight", "->", "straight"]
    assert line.endswith("(3 episodes, batched)  listed 0.50 (2 episodes, batched)  straight_dueling_attention.pt")


def test_evaluate_zoo_without_agents_names_the_fix(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(zoo, "ZOO_DIR", tmp_path / "empty")
    with pytest.raises(SystemExit):
        evaluate.main(["--zoo"])
    assert "python -m trl_torchrl.reproduce --publish-zoo" in capsys.readouterr().err


def test_the_package_ships_the_study_agents():
    """The zoo the package installs: one seed-0 agent per task, algo and recipe (the default and the paper's),
    each small, loading and describing its own run."""
    shipped = zoo.entries()
    assert {(e["task"], e["algo"], e["recipe"]) for e in shipped} == {
        (t, a, r) for t in ("left", "straight", "right") for a in ("dqn", "dueling") for r in ("attention", "paper")}
    for entry in shipped:
        path = zoo.ZOO_DIR / entry["file"]
        assert path.stat().st_size < 1_000_000 and entry["seed"] == 0
        ckpt = checkpoint.load(path)
        assert (ckpt["config"]["task"]["name"], ckpt["config"]["algo"]["name"]) == (entry["task"], entry["algo"])
        assert 0 <= entry["eval"]["success_rate"] <= 1 and entry["eval"]["episodes"] == 200
