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


def filled(prioritized=True, members=2, seeds=(1, 2), **kw):
    replay = StackedReplay(members, 64, 4000, [torch.Generator().manual_seed(s) for s in seeds],
                           prioritized=prioritized, **kw)
    for b in stream(members, 4, 5):
        replay.extend(b)
    return replay


def test_prioritized_draws_follow_the_td_errors_and_weigh_them_back():
    replay = filled(alpha=0.5, beta=0.4, beta_updates=100)
    ids = torch.tensor([[0.0], [10_000.0]])  # each member's first transition
    drawn = replay.sample()["observation"][..., 0]  # 4000 draws: every one of the 20 stored transitions
    replay.update_priority(torch.where(drawn == ids, 9.0, 1.0))  # the first: nine times the others' TD error
    sample = replay.sample([0, 100])
    first = sample["observation"][..., 0] == ids
    share = first.float().mean(1)  # p^alpha: 3 against 1 each for the 19 others -> 3/22
    assert torch.allclose(share, torch.full((2,), 3 / 22), atol=0.02)
    weight = sample["weight"]
    p = torch.where(first, 3.0, 1.0) * (1 + 1e-6) ** 0.5
    expected = torch.stack([(p[0] / p[0].min()) ** -0.4, (p[1] / p[1].min()) ** -1.0])  # beta annealed to 1
    assert torch.allclose(weight, expected.float(), rtol=1e-4)


def test_prioritized_new_transitions_get_the_largest_priority_so_far():
    replay = filled()
    replay.sample()
    replay.update_priority(torch.full((2, 4000), 4.0))
    replay.extend(stream(2, 4, 1, seed=5)[0])
    assert torch.allclose(replay.priority[:, 20:24], torch.tensor(4.0 + 1e-6, dtype=torch.float64) ** 0.6)


def test_prioritized_members_sample_apart_and_resume_from_their_state():
    a, b = filled(), filled(seeds=(1, 3))
    for r in (a, b):
        r.sample()
        r.update_priority(torch.rand(2, 4000, generator=torch.Generator().manual_seed(7)))
    b.priority[1] *= torch.rand(64, generator=torch.Generator().manual_seed(8), dtype=torch.float64)
    sa, sb = a.sample([3, 3]), b.sample([3, 3])
    assert torch.equal(sa["observation"][0], sb["observation"][0]) and torch.equal(sa["weight"][0], sb["weight"][0])
    assert not torch.equal(sa["observation"][1], sb["observation"][1])
    restored = StackedReplay(2, 64, 4000, [torch.Generator(), torch.Generator()], prioritized=True)
    for k in range(2):
        restored.load_member_state_dict(k, a.member_state_dict(k))
    assert torch.equal(restored.sample([5, 5])["observation"], a.sample([5, 5])["observation"])
    with pytest.raises(ValueError, match="algo.replay"):
        filled(prioritized=False).load_member_state_dict(0, a.member_state_dict(0))
