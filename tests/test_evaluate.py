"""Greedy evaluation in-process: one episode record for every way of playing, and the matrix's figures."""

from __future__ import annotations

import pytest
import torch
from conftest import REPO

from trl_torchrl.envs import make_env
from trl_torchrl.apps.evaluate import plot_matrix
from trl_torchrl.evaluation import episode_metrics, run_episodes

KEYS = ["return", "length", "distance", "speed", "crashed", "arrived", "success"]


def test_episode_metrics_is_one_record_of_plain_floats():
    ep = episode_metrics(total_reward=torch.tensor([1.5]), length=torch.tensor(3), mean_speed=torch.tensor(7.25),
                         distance=12.0, crashed=torch.tensor([False]), arrived=torch.tensor([True]))
    assert list(ep) == KEYS
    assert ep == {"return": 1.5, "length": 3, "distance": 12.0, "speed": 7.25, "crashed": 0.0, "arrived": 1.0,
                  "success": 1.0}  # success: arrived without a crash
    assert episode_metrics(total_reward=0, length=1, mean_speed=0, distance=0, crashed=1, arrived=1)["success"] == 0.0


@pytest.mark.parametrize("backend", ["highway", "batched"])
def test_both_backends_play_into_the_same_record(backend):
    size = {"batch_size": 2} if backend == "batched" else {}
    env = make_env("left", backend=backend, duration=3, **size)
    top = int(env.action_spec.space.n) - 1
    episodes = run_episodes(env, lambda td: td.set("action", torch.full(td.batch_size, top)), 2)
    env.close()
    assert len(episodes) == 2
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


def test_fidelity_benchmark_cells_are_episode_records(monkeypatch):
    # benchmarks/ is scripts, not a package: imported as the script imports its own directory
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    import fidelity

    highway = fidelity.highway_episodes("left", "accelerate", 2)
    batched = fidelity.batched_episodes("left", "accelerate", 8)
    for cell, n in ((highway, 2), (batched, 8)):
        assert list(cell) == list(fidelity.METRICS) and all(len(v) == n for v in cell.values())
        assert ((1 <= cell["length"]) & (cell["length"] <= 15)).all()
        assert set(cell["crashed"]) <= {0.0, 1.0} and (cell["speed"] > 0).all()
