"""The stacked replay's n-step returns against a walk along each scene's own transitions."""

import pytest
import torch

from trl_torchrl.learn.replay import StackedReplay


def stream(members: int, scenes: int, steps: int, seed: int = 0):
    """Per step, [K, B] transitions; the observation is a unique id (member, step, scene), dones at random."""
    g = torch.Generator().manual_seed(seed)
    batches = []
    for t in range(steps):
        ids = torch.tensor([[[k * 10_000 + t * 100 + j] for j in range(scenes)] for k in range(members)],
                           dtype=torch.float32)
        done = (torch.rand(members, scenes, generator=g) < 0.3).float()
        batches.append({"observation": ids, "action": torch.zeros(members, scenes, dtype=torch.int64),
                        "next_observation": ids + 0.5, "reward": torch.rand(members, scenes, generator=g),
                        "terminated": done * (torch.rand(members, scenes, generator=g) < 0.5), "done": done})
    return batches


def reference(batches, k: int, obs_id: float, n: int, gamma: float):
    """The n-step return of the transition whose observation is `obs_id`, walking its scene forward."""
    t, j = int(obs_id - k * 10_000) // 100, int(obs_id - k * 10_000) % 100
    ret, m = 0.0, 0
    while m < n and t + m < len(batches):
        b = batches[t + m]
        ret += gamma ** m * float(b["reward"][k, j])
        last = b
        m += 1
        if b["done"][k, j] > 0.5:
            break
    return ret, gamma ** m, float(last["next_observation"][k, j]), float(last["terminated"][k, j])


@pytest.mark.parametrize("capacity", [256, 64, 50])  # not yet full; full, wrapping at a step or mid-step
def test_n_step_returns_walk_each_scenes_episode(capacity):
    n, gamma, batches = 3, 0.9, stream(2, 4, 30)
    replay = StackedReplay(2, capacity, 256, [torch.Generator().manual_seed(s) for s in (1, 2)], n_steps=n,
                           gamma=gamma)
    for b in batches:
        replay.extend(b)
    sample = replay.sample()
    for k in range(2):
        for i in range(256):
            ret, discount, nxt, term = reference(batches, k, float(sample["observation"][k, i, 0]), n, gamma)
            assert float(sample["reward"][k, i]) == pytest.approx(ret, rel=1e-5)
            assert float(sample["discount"][k, i]) == pytest.approx(discount, rel=1e-6)
            assert float(sample["next_observation"][k, i, 0]) == nxt
            assert float(sample["terminated"][k, i]) == term


def test_one_step_sample_is_the_stored_transition():
    batches = stream(1, 4, 5)
    replay = StackedReplay(1, 64, 32, [torch.Generator().manual_seed(0)])
    for b in batches:
        replay.extend(b)
    sample = replay.sample()
    assert "discount" not in sample and "done" not in sample
    assert torch.equal(sample["next_observation"], sample["observation"] + 0.5)


def test_n_step_replay_needs_the_same_scenes_every_extend():
    replay = StackedReplay(1, 64, 8, [torch.Generator()], n_steps=2, gamma=0.9)
    a, b = stream(1, 4, 1)[0], stream(1, 3, 1)[0]
    replay.extend(a)
    with pytest.raises(ValueError, match="one transition per scene"):
        replay.extend(b)
