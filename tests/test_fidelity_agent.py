"""A trained agent's highway-env episodes shadowed on the batched backend, decision by decision
(`benchmarks/crosseval_bias.py`): the step-level fidelity checks step both backends with the same actions and
compare vehicle states; this compares what the agent sees and does, on the states a trained agent visits (spawning
on), and the episode ends."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ZOO = REPO / "trl_torchrl" / "zoo"


@pytest.mark.parametrize("task,algo", [("left", "dueling"), ("straight", "dqn")])
def test_a_trained_agent_sees_and_does_the_same_on_both_backends(monkeypatch, task, algo):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))  # scripts, imported as the script imports its directory
    from crosseval_bias import shadow

    path = ZOO / f"{task}_{algo}_attention.pt"
    if not path.exists():
        pytest.skip(f"the shipped zoo has no {path.name}")
    r = shadow(path, task, scenes=2, verbose=False)
    counts = r["counts"]
    assert counts["decisions"] >= 10 and counts["not_copied"] == 0
    # observation (clock included), the greedy action on it, and the crash / arrival flags after each decision
    assert (counts["obs_differ"], counts["action_differ"], counts["flags_differ"]) == (0, 0, 0), r["first"]
