"""`benchmarks/collisions.py`: the replay that keeps each scene's first episode to its end plays the evaluation's
episodes, and each collision names a vehicle that collided in that decision."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
ZOO = REPO / "trl_torchrl" / "zoo"


def test_collision_replay_plays_the_evaluation_episodes(monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))  # scripts, imported as the script imports its directory
    from collisions import collisions

    from trl_torchrl import checkpoint
    from trl_torchrl.config import env_overrides_from
    from trl_torchrl.envs import make_env
    from trl_torchrl.evaluation import EVAL_SEED, checkpoint_episodes
    from trl_torchrl.transfer import load_expert

    path = ZOO / "left_dueling_attention.pt"
    if not path.exists():
        pytest.skip(f"the shipped zoo has no {path.name}")
    torch.set_num_threads(1)
    n = 48
    reference, _ = checkpoint_episodes(path, "left", n, "batched")
    env_cfg = checkpoint.load(path)["config"]["env"]
    env = make_env("left", seed=EVAL_SEED, backend="batched", batch_size=n, **env_overrides_from(env_cfg))
    found, success = collisions(load_expert(path, env, env_cfg["action"], torch.device("cpu"))[0], env, back=15)
    env.close()
    assert success == [int(e["success"]) for e in reference]
    assert [f is not None for f in found] == [bool(e["crashed"]) for e in reference]
    hits = [f for f in found if f is not None]
    assert hits, "no collision in these scenes: pick more"
    for f in hits:
        assert f["decision"] == next(e["length"] for e, g in zip(reference, found) if g is f)
        # success was reachable from the start (or never), and last reachable `last_chance` decisions before
        chances = f["reachable_k_before"]
        assert len(chances) == f["decision"]
        if f["last_chance"] is None:
            assert not any(chances)
        else:
            assert chances[f["last_chance"] - 1] and not any(chances[: f["last_chance"] - 1])
