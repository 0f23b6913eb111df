"""`benchmarks/oracle.py`'s hypotheses: what `--observed` and `--targets` take from the planner's copies of a scene,
and what they keep."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]


def test_hypotheses_keep_only_what_the_observation_shows(monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))  # scripts, imported as the script imports its directory
    from oracle import hypotheses

    from trl_torchrl.envs.batched.env import BatchedIntersectionEnv
    from trl_torchrl.envs.batched.sim import Simulator

    torch.set_num_threads(1)
    env = BatchedIntersectionEnv("left", batch_size=8, seed=3)
    env.reset()
    for _ in range(4):  # traffic builds up: more vehicles than the observation's 14
        env.sim.step(torch.full((8,), 2))
    start, m = env.sim.state, 2
    full = hypotheses(start, m, 4)
    # an observation that holds every vehicle leaves the copies as they were
    everyone = Simulator(dataclasses.replace(env.sim.cfg, vehicles_count=32, see_behind=True), 1)
    assert torch.equal(hypotheses(start, m, 4, everyone).alive, full.alive)
    # the paper's observation: each copy holds the ego and the observed vehicles, and nothing else
    observer = Simulator(env.sim.cfg, 1)
    idx, present = observer.observed(start)
    seen = torch.zeros_like(start.alive)
    seen[:, 0] = True
    seen.scatter_(1, idx, present)
    kept = hypotheses(start, m, 4, observer)
    assert torch.equal(kept.alive, (start.alive & seen).repeat(m, 1))
    assert int(kept.alive.sum()) < int(full.alive.sum())  # the scenes had vehicles it does not see
    assert torch.equal(kept.x[kept.alive], full.x[kept.alive])  # what it keeps is untouched
    # targets read off the speeds: moving drivers keep their speed, nobody yields, the ego is not touched
    believed = hypotheses(start, m, 4, observer, targets="speed")
    others = believed.alive.clone()
    others[:, 0] = False
    moving = others & (believed.speed >= 1.0)
    assert torch.equal(believed.target_speed[moving], believed.speed[moving])
    assert not believed.yielding[others].any()
    assert torch.equal(believed.target_speed[:, 0], start.target_speed[:, 0].repeat(m))
    drawn = hypotheses(start, m, 4, observer, targets="spawn")
    assert not torch.equal(drawn.target_speed[others], full.target_speed[others])
