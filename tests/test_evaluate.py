"""Greedy evaluation in-process: one episode record for every way of playing, the matrix's figures, and the
command's checks before its first cell."""

from __future__ import annotations

import json

import pytest
import torch
from conftest import REPO

from trl_torchrl.apps.evaluate import plot_matrix
from trl_torchrl.envs import make_env
from trl_torchrl.evaluation import episode_metrics, run_episodes

KEYS = ["return", "length", "distance", "speed", "crashed", "arrived", "success"]


def test_episode_metrics_is_one_record_of_plain_numbers():
    ep = episode_metrics(total_reward=torch.tensor([1.5]), length=torch.tensor(3), mean_speed=torch.tensor(7.25),
                         distance=12.0, crashed=torch.tensor([False]), arrived=torch.tensor([True]))
    assert list(ep) == KEYS
    assert ep == {"return": 1.5, "length": 3, "distance": 12.0, "speed": 7.25, "crashed": 0, "arrived": 1,
                  "success": 1}  # success: arrived without a crash
    # floats and 0/1 ints, as episodes.csv writes them ("1", not "1.0")
    assert [type(v) for v in ep.values()] == [float, int, float, float, int, int, int]
    assert episode_metrics(total_reward=0, length=1, mean_speed=0, distance=0, crashed=1, arrived=1)["success"] == 0


def test_training_rows_carry_the_episode_record():
    from tensordict import TensorDict

    from trl_torchrl.learn.episodes import EpisodeTracker

    class Schedule:
        eps, p_expert = 0.5, 0.0

    def batch(done, reward, speed):  # two scenes, one transition each
        nxt = {"done": torch.tensor([[done], [False]]), "episode_reward": torch.tensor([[reward], [0.0]]),
               "step_count": torch.tensor([[2], [1]]), "speed": torch.tensor([[speed], [1.0]]),
               "distance": torch.tensor([[20.0], [5.0]]), "crashed": torch.tensor([[True], [False]]),
               "arrived": torch.tensor([[False], [False]]), "success": torch.tensor([[False], [False]])}
        return TensorDict({"next": nxt, "collector": {"traj_ids": torch.tensor([0, 1])},
                           "transfer_rule": torch.tensor([1, 2])}, [2])

    tracker, counters = EpisodeTracker(), {"episodes": 0, "frames": 4}
    assert list(tracker.finished(batch(False, -1.0, 6.0), counters, Schedule())) == []
    tracker.add_updates([0.25, 0.75], [2.0])
    (row,) = tracker.finished(batch(True, -4.5, 8.0), counters, Schedule())
    want = episode_metrics(total_reward=-4.5, length=2, mean_speed=7.0, distance=20.0, crashed=True, arrived=False,
                           success=False)
    assert {k: row[k] for k in KEYS} == want and list(row)[2:2 + len(KEYS)] == KEYS
    assert row["episode"] == counters["episodes"] == 1 and row["td_loss"] == 0.5 and row["max_q"] == 2.0


@pytest.mark.parametrize("backend", ["highway", "batched"])
def test_both_backends_play_into_the_same_record(backend):
    size = {"batch_size": 2} if backend == "batched" else {}
    env = make_env("left", backend=backend, duration=3, **size)
    top = int(env.action_spec.space.n) - 1
    told = []
    episodes = run_episodes(env, lambda td: td.set("action", torch.full(td.batch_size, top)), 2,
                            on_episode=told.append)
    with pytest.raises(ValueError, match="episodes must be a whole number >= 1, got 0"):  # summarize's IndexError
        run_episodes(env, lambda td: td, 0)
    env.close()
    assert len(episodes) == 2 and told == (episodes if backend == "highway" else [])  # batched: all at once
    for ep in episodes:
        assert list(ep) == KEYS and 1 <= ep["length"] <= 3 and type(ep["length"]) is int
        assert ep["success"] == float(ep["arrived"] and not ep["crashed"])


def test_matrix_figures_are_the_reports(tmp_path, monkeypatch):
    from trl_torchrl.report import figures

    drawn = []
    for name in ("heatmaps", "return_bars"):
        original = getattr(figures, name)
        monkeypatch.setattr(figures, name, lambda *a, _f=original, _n=name, **k: drawn.append(_n) or _f(*a, **k))
    cells = [{"mode": mode, "source": source, "algo": algo, "task": task, "episodes": 2, "return": 1.0 + i,
              "success_rate": 0.5, "no_collision_rate": 1.0}
             for mode in ("zero_shot", "transfer") for source in ("left", "straight") for algo in ("dqn", "dueling")
             for i, task in enumerate(("left", "straight", "right"))]
    written = plot_matrix(cells, tmp_path)
    names = sorted(p.name for p in written)
    assert names == sorted(f"{stem}_{mode}.png" for mode in ("zero_shot", "transfer")
                           for stem in ("heatmap_no_collision_rate", "heatmap_success_rate", "returns"))
    assert all(p.stat().st_size > 1000 for p in written)
    assert sorted(drawn) == ["heatmaps"] * 4 + ["return_bars"] * 2  # Figs. 8-10 drawn by report/figures.py
    (tmp_path / "notes.png").write_bytes(b"")  # not the matrix's
    (tmp_path / "heatmap_mine.png").write_bytes(b"")
    zero_shot = [c for c in cells if c["mode"] == "zero_shot"]
    assert len(plot_matrix(zero_shot, tmp_path)) == 3 and len(list(tmp_path.glob("*.png"))) == 8  # added to
    again = plot_matrix(zero_shot, tmp_path, replace=True)  # an earlier matrix replaced: its transfer figures go
    assert sorted(p.name for p in tmp_path.glob("*.png")) == sorted([*(p.name for p in again), "notes.png",
                                                                     "heatmap_mine.png"])


def test_fidelity_benchmark_cells_are_episode_records(monkeypatch):
    # benchmarks/ is scripts, not a package: imported as the script imports its own directory
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    import fidelity

    highway = fidelity.highway_episodes("left", "accelerate", 2)
    batched, skipped = fidelity.batched_episodes("left", "accelerate", 8)
    assert skipped == 0  # 8 scenes never fill their 32 slots
    for cell, n in ((highway, 2), (batched, 8)):
        assert list(cell) == list(fidelity.METRICS) and all(len(v) == n for v in cell.values())
        assert ((1 <= cell["length"]) & (cell["length"] <= 15)).all()
        assert set(cell["crashed"]) <= {0.0, 1.0} and (cell["speed"] > 0).all()


def test_fidelity_report_goes_into_a_new_directory(monkeypatch, tmp_path):
    """--out in a directory that does not exist yet: made, not a traceback after the episodes."""
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    import fidelity

    out = tmp_path / "new" / "report.json"
    monkeypatch.setattr("sys.argv", ["fidelity.py", "--tasks", "right", "--policies", "brake", "--scenes", "0",
                                     "--highway-episodes", "2", "--batched-episodes", "4", "--out", str(out)])
    fidelity.main()
    cell = json.loads(out.read_text())["distribution"]["right/brake"]
    assert cell["batched_spawns_skipped"] == 0 and cell["arrived"]["batched"] == 0.0  # braking never arrives
    assert out.with_suffix(".csv").is_file() and out.with_name("report_differences.png").is_file()


def test_split_episodes_play_the_same_scenes_as_one_env():
    from functools import partial

    from trl_torchrl.evaluation import split_episodes
    from trl_torchrl.modules import make_greedy_policy, make_qnet

    make = partial(make_env, "left", duration=4)
    env = make()
    torch.manual_seed(0)
    qnet = make_qnet("dqn", env.observation_spec["observation"].shape, int(env.action_spec.space.n), [8], "mlp")
    policy = make_greedy_policy(qnet, env.action_spec)  # a picklable policy: the spawned worker gets a copy
    one = run_episodes(env, policy, 3)
    assert split_episodes(env, make, policy, 3, workers=2) == one  # scenes 0-1 here, 2 in a worker
    assert run_episodes(env, policy, 2, first=1) == one[1:]
    env.close()


def saved_env(path, **extra):
    """A checkpoint that holds only the trainer's default `env` node, with `extra` as its env.extra: what the
    command's checks read before any cell runs."""
    from omegaconf import OmegaConf

    from trl_torchrl import checkpoint
    from trl_torchrl.config import EnvConfig

    checkpoint.save(path, {"config": {"env": {**OmegaConf.to_container(OmegaConf.structured(EnvConfig)),
                                              "extra": extra}}})
    return str(path)


@pytest.fixture
def cells_run(monkeypatch):
    """The command's cells, recorded instead of played."""
    from trl_torchrl.apps import evaluate

    played = []

    def cell(path, task, episodes, online, backend, on_episode=None):
        played.append((path, task, backend))
        return {"checkpoint": path, "trained_on": "left", "algo": "dqn", "task": task, "backend": backend,
                "episodes": episodes, "success_rate": 1.0, "no_collision_rate": 1.0, "return": 0.0}

    monkeypatch.setattr(evaluate, "evaluate_checkpoint", cell)
    return played


@pytest.mark.parametrize("sources", [["CHECKPOINT", "--zoo"], ["CHECKPOINT", "--matrix", "runs"],
                                     ["--matrix", "runs", "--zoo"]])
def test_evaluate_takes_one_source_of_cells(sources, tmp_path, capsys, cells_run):
    from trl_torchrl.apps.evaluate import main

    path = saved_env(tmp_path / "a.pt")
    argv = [a for s in sources for a in (["--checkpoint", path] if s == "CHECKPOINT" else [s])]
    with pytest.raises(SystemExit) as exit_:
        main([*argv, "--out", str(tmp_path / "out")])
    assert exit_.value.code == 2 and "not allowed with argument" in capsys.readouterr().err
    assert not cells_run and not (tmp_path / "out").exists()


def test_evaluate_checks_every_checkpoint_before_the_first_cell(tmp_path, capsys, cells_run):
    from trl_torchrl.apps.evaluate import main

    good, missing, out = saved_env(tmp_path / "a.pt"), tmp_path / "none.pt", tmp_path / "out"
    with pytest.raises(SystemExit) as exit_:
        main(["--checkpoint", good, str(missing), "--tasks", "left", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and err == f"error: no checkpoint at {missing}: check the path, or train one first"
    assert not cells_run and not out.exists()  # the first checkpoint's cells did not run either

    odd = saved_env(tmp_path / "odd.pt", policy_frequency=2)  # highway-env takes it; the batched backend does not
    with pytest.raises(SystemExit) as exit_:
        main(["--checkpoint", good, odd, "--backend", "batched", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and "\n" not in err and err.startswith(
        f"error: {odd} cannot be evaluated on the batched backend: the batched backend does not model "
        "policy_frequency") and err.endswith("(here: --backend highway)"), err
    assert not cells_run and not out.exists()

    main(["--checkpoint", good, odd, "--tasks", "right", "--out", str(out)])  # on highway-env both play
    assert cells_run == [(good, "right", "highway"), (odd, "right", "highway")]
    assert (out / "evaluation.csv").is_file()


@pytest.mark.parametrize("argv,message", [
    (["--zoo", "--tasks", "left"], "--zoo evaluates each shipped agent on its own task: drop --tasks"),
    (["--matrix", "runs", "--backend", "batched"],
     "--matrix evaluates every source on every target in highway-env: drop --backend"),
    (["--checkpoint"], "expected at least one argument"),
    (["--matrix", "/no/such/runs"], "--matrix /no/such/runs is not a directory: give the runs directory"),
    (["--zoo", "--bogus"], "unrecognized arguments: --bogus (python -m trl_torchrl.evaluate --help lists the options)"),
])
def test_evaluate_options_that_would_be_ignored_are_errors(argv, message, tmp_path, capsys, cells_run):
    from trl_torchrl.apps.evaluate import main

    with pytest.raises(SystemExit) as exit_:
        main([*argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and message in err and err.count("\n") == 1, err
    assert not cells_run and not (tmp_path / "out").exists()


def test_evaluate_refuses_to_replace_an_earlier_evaluation(tmp_path, capsys, cells_run):
    from trl_torchrl.apps.evaluate import main

    good, out = saved_env(tmp_path / "a.pt"), tmp_path / "out"
    main(["--checkpoint", good, "--tasks", "left", "--out", str(out)])
    before = (out / "evaluation.json").read_text()
    cells_run.clear()
    with pytest.raises(SystemExit) as exit_:
        main(["--checkpoint", good, "--tasks", "right", "--out", str(out)])
    assert exit_.value.code == 2 and "pass --overwrite to replace them" in capsys.readouterr().err
    assert not cells_run and (out / "evaluation.json").read_text() == before  # refused before any cell ran
    main(["--checkpoint", good, "--tasks", "right", "--out", str(out), "--overwrite"])
    assert cells_run == [(good, "right", "highway")] and (out / "evaluation.json").read_text() != before


def test_evaluate_into_a_file_stops_before_the_first_cell(tmp_path, capsys, cells_run):
    from trl_torchrl.apps.evaluate import main

    (tmp_path / "afile").write_text("an earlier file")
    with pytest.raises(SystemExit) as exit_:
        main(["--checkpoint", saved_env(tmp_path / "a.pt"), "--out", str(tmp_path / "afile")])
    assert exit_.value.code == 2 and "--out " + str(tmp_path / "afile") + " is a file" in capsys.readouterr().err
    assert not cells_run and (tmp_path / "afile").read_text() == "an earlier file"


def test_the_zoo_evaluation_says_each_agent_as_it_is_done(tmp_path, capsys):
    from trl_torchrl import zoo
    from trl_torchrl.apps.evaluate import main

    if not zoo.entries():
        pytest.skip("no shipped zoo")
    main(["--zoo", "--backend", "batched", "--episodes", "2", "--out", str(tmp_path / "out")])
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("[")]
    n = len(zoo.entries())
    assert [line.split("]")[0] for line in lines] == [f"[{i}/{n}" for i in range(1, n + 1)] and "s so far)" in lines[-1]


def test_the_evaluation_says_how_far_a_cell_has_come_in_a_log(capsys):
    from trl_torchrl.apps.evaluate import CellProgress

    now = [0.0]
    progress = CellProgress(2, 4, every=60.0, clock=lambda: now[0])
    for t, success in ((30, 1), (70, 0), (100, 1), (150, 1)):  # a line once a minute; none once the cell is done
        now[0] = t
        progress.episode({"success": success})
    progress.cell("a.pt on left: success 0.75")
    now[0] = 200.0
    progress.episode({"success": 0})
    assert capsys.readouterr().err.splitlines() == [
        "[1/2] 2/4 episodes, success 0.50 (70 s so far)",
        "[1/2] a.pt on left: success 0.75 (150 s so far)"]
    now[0] = 211.0  # the minute counts from the last line, the cell's
    progress.episode({"success": 0})
    assert capsys.readouterr().err == "[2/2] 2/4 episodes, success 0.00 (211 s so far)\n"
