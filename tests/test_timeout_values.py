"""`benchmarks/timeout_values.py`: the replay plays the evaluation's episodes, the realised return is the episode's
discounted reward to its end, and the clock sweep changes only the clock."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from conftest import zoo_greedy

from trl_torchrl.envs.transforms import TimeLeft

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def replay(monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))  # scripts, imported as the script imports its directory
    import timeout_values

    policy, env, path = zoo_greedy("left_dueling_attention.pt", "left", 48)
    assert any(isinstance(t, TimeLeft) for t in env.transform), "the sweep needs a network that observes the clock"
    yield timeout_values, policy, env, path
    env.close()


def test_the_replay_plays_the_evaluation_episodes_and_their_returns(replay):
    from trl_torchrl.evaluation import checkpoint_episodes

    timeout_values, policy, env, path = replay
    reference, _ = checkpoint_episodes(path, "left", 48, "batched")
    played = timeout_values.play(policy, env, gamma=1.0)
    assert played["alive"].sum(1).tolist() == [e["length"] for e in reference]
    assert played["outcome"] == ["success" if e["success"] else "collision" if e["crashed"] else "timeout"
                                 for e in reference]
    # undiscounted, the return from the first decision is the episode's total reward
    assert played["realised"][:, 0].tolist() == pytest.approx([e["return"] for e in reference], abs=1e-4)
    assert not played["realised"][~played["alive"]].any()
    assert torch.isnan(played["phantom"]).sum() == 0  # every scene's episode ended, and its last state was valued
    discounted = timeout_values.play(policy, env, gamma=0.5)["realised"]
    first = discounted[:, 0]
    rewards = torch.diff(played["realised"].flip(1), dim=1, prepend=torch.zeros(48, 1)).flip(1)  # r_t from G_t
    assert first.tolist() == pytest.approx(
        [sum(0.5 ** t * float(r) for t, r in enumerate(row)) for row in rewards], abs=1e-4)


def test_the_sweep_changes_only_the_clock(replay):
    timeout_values, policy, env, _ = replay
    played = timeout_values.play(policy, env, gamma=0.95)
    obs, alive = played["observations"], played["alive"]
    t = 3  # decision 4: every state shows the same clock, 1 - 3/15
    states = obs[:, t][alive[:, t]]
    own = float(states[0, 0, -1])
    assert own == pytest.approx(1 - t / 15) and (states[:, 0, -1] == own).all()
    (same, later) = timeout_values.clock_sweep(policy, states, [own, 0.0])
    with torch.no_grad():
        as_played = policy(timeout_values.td_of(states))["action_value"].max(-1).values.mean()
    assert same["states"] == later["states"] == len(states) > 0
    assert same["max_q"] == pytest.approx(float(as_played))  # at the states' own clock: Q as they were played
    assert later["max_q"] != pytest.approx(same["max_q"])  # the network reads the clock


def test_the_ego_speed_is_the_simulators(replay):
    from torchrl.envs.utils import step_mdp

    timeout_values, _, env, _ = replay
    td = env.reset()
    for action in (0, 0, 1, 2):  # brake to a stop, hold, accelerate: 5, 0, 0, 5 m/s from 10
        td["action"] = torch.full((48,), action)
        td = env.step(td)
        assert timeout_values.ego_speed(td["next", "observation"]).tolist() == pytest.approx(
            env.base_env.sim.state.speed[:, 0].tolist(), abs=1e-4)
        td = step_mdp(td)


def test_the_table_puts_the_networks_that_wait_out_the_clock_apart(monkeypatch, tmp_path):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    from timeout_values import table

    def net(timeout, q1, q0):
        return {"timeout_rate": timeout, "success_rate": 1 - timeout, "train_episodes": 4000, "phantom": q0,
                "overestimate_timeout": 1.0, "clock_sweep": [{"clock": 1.0, "max_q": q1}, {"clock": 0.2, "max_q": 1.0},
                                                             {"clock": 0.0, "max_q": q0}]}

    f = tmp_path / "variant" / "left.json"
    f.parent.mkdir()
    f.write_text(json.dumps({"task": "left", "networks": [net(0.8, 2.0, 5.0), net(0.1, 3.0, 1.0), net(0.2, 3.0, 4.0)]}))
    rows = table([str(f)]).splitlines()[2:]
    assert rows == [
        "| variant (waits out the clock) | left | 1 | 4000 | 0.20 | 0.80 | 5.00 | 1.00 | 2.00 / 1.00 / 5.00 | 1 |",
        "| variant (the others) | left | 2 | 4000 | 0.85 | 0.15 | 2.50 | 1.00 | 3.00 / 1.00 / 2.50 | 1 |"]


def test_the_table_of_a_file_it_did_not_write_is_one_line(monkeypatch, tmp_path, bad_input):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    from timeout_values import table

    for text in ("# not json", '{"task": "left"}', "[1, 2]"):
        (tmp_path / "other.json").write_text(text)
        with bad_input(f"^error: {tmp_path / 'other.json'} is no timeout_values.py output: give the JSON files"):
            table([str(tmp_path / "other.json")])
