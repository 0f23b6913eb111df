"""`benchmarks/collisions.py`: the replay that keeps each scene's first episode to its end plays the evaluation's
episodes, and each collision names a vehicle that collided in that decision."""

from __future__ import annotations

from pathlib import Path

from conftest import zoo_greedy

REPO = Path(__file__).resolve().parents[1]


def test_collision_replay_plays_the_evaluation_episodes(monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))  # scripts, imported as the script imports its directory
    from collisions import collisions

    from trl_torchrl.evaluation import checkpoint_episodes

    n = 48
    policy, env, path = zoo_greedy("left_dueling_attention.pt", "left", n)
    reference, _ = checkpoint_episodes(path, "left", n, "batched")
    found, success = collisions(policy, env, back=15)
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
