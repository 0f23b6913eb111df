"""Q-networks, the DQN loss and target updates, and the three-rule exploration module."""

from __future__ import annotations

import math

import pytest
from conftest import REPO
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import Categorical
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import DQNLoss, HardUpdate

from trl_torchrl.modules import TransferExploration, epsilon, make_greedy_policy, make_qnet, net_config
from trl_torchrl.modules.qnets import fourier_rows
from trl_torchrl.modules.exploration import EXPERT, RANDOM, STUDENT

OBS = (15, 5)
SPEC = Categorical(3)


def batch(n=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    return TensorDict({"observation": torch.randn(n, *OBS, generator=g)}, batch_size=[n])


def test_dueling_heads_combine_as_eq_11_and_12():
    torch.manual_seed(0)
    policy = make_greedy_policy(make_qnet("dueling", OBS, 3), SPEC)
    td = policy(batch())
    v, a, q = td["state_value"], td["advantage"], td["action_value"]
    assert v.shape == (64, 1) and a.shape == (64, 3)
    torch.testing.assert_close(a.mean(-1), torch.zeros(64), atol=1e-6, rtol=0)
    torch.testing.assert_close(q, v + a)  # a is already mean-subtracted
    assert torch.equal(td["action"], q.argmax(-1)) and torch.equal(td["action"], a.argmax(-1))


def test_dqn_net_writes_action_values_only():
    td = make_greedy_policy(make_qnet("dqn", OBS, 3), SPEC)(batch())
    assert td["action_value"].shape == (64, 3) and "state_value" not in td.keys()
    with pytest.raises(ValueError, match="valid algos are dqn, dueling"):
        make_qnet("ppo", OBS, 3)


def transitions(n=64, seed=0):
    td = batch(n, seed)
    g = torch.Generator().manual_seed(seed + 1)
    td["action"] = torch.randint(0, 3, (n,), generator=g)
    td["next"] = TensorDict({"observation": torch.randn(n, *OBS, generator=g), "reward": torch.randn(n, 1, generator=g),
                             "done": torch.zeros(n, 1, dtype=torch.bool),
                             "terminated": torch.zeros(n, 1, dtype=torch.bool)}, batch_size=[n])
    return td


@pytest.mark.parametrize("algo", ["dqn", "dueling"])
def test_td_loss_falls_on_a_fixed_batch(algo):
    torch.manual_seed(0)
    loss = DQNLoss(make_greedy_policy(make_qnet(algo, OBS, 3), SPEC), delay_value=True, action_space=SPEC)
    loss.make_value_estimator(gamma=0.95)
    opt = torch.optim.Adam(loss.parameters(), lr=1e-3)
    data = transitions()
    first = loss(data)["loss"].item()
    for _ in range(100):
        opt.zero_grad()
        loss(data)["loss"].backward()
        opt.step()
    assert loss(data)["loss"].item() < 0.2 * first


def test_target_network_changes_only_on_update():
    torch.manual_seed(0)
    loss = DQNLoss(make_greedy_policy(make_qnet("dueling", OBS, 3), SPEC), delay_value=True, action_space=SPEC)
    updater = HardUpdate(loss, value_network_update_interval=3)
    opt = torch.optim.Adam(loss.parameters(), lr=1e-2)

    def target():
        return torch.cat([p.detach().flatten() for p in loss.target_value_network_params.values(True, True)])

    def online():
        return torch.cat([p.detach().flatten() for p in loss.value_network_params.values(True, True)])

    before = target().clone()
    data = transitions()
    for step in range(4):
        opt.zero_grad()
        loss(data)["loss"].backward()
        opt.step()
        updater.step()
        if step < 3:
            assert torch.equal(target(), before)  # online weights moved, the target did not
            assert not torch.equal(online(), before)
    assert torch.equal(target(), online())  # copied on the 4th update (counter reached the interval)


class Constant(torch.nn.Module):
    def __init__(self, action):
        super().__init__()
        self.action = action

    def forward(self, obs):
        return torch.full(obs.shape[:-2], self.action, dtype=torch.int64)


def constant_policy(action):
    return TensorDictModule(Constant(action), in_keys=["observation"], out_keys=["action"])


def three_rule(t, beta0=0.6, t_tran=1000, eps_init=0.5, eps_end=0.5):
    module = TransferExploration(SPEC, constant_policy(0), beta0=beta0, transfer_steps=t_tran, eps_init=eps_init,
                                 eps_end=eps_end, exploration_steps=1000)
    module.step(t)
    return TensorDictSequential(constant_policy(1), module), module


@pytest.mark.parametrize("t", [0, 500, 1500])
def test_rule_frequencies_match_eq_13(t):
    torch.manual_seed(0)
    policy, module = three_rule(t)
    p1 = 0.6 * max(0.0, 1 - t / 1000)
    expected = {EXPERT: p1, RANDOM: 0.5 * (1 - p1), STUDENT: 0.5 * (1 - p1)}
    assert module.p_expert == pytest.approx(p1)
    n = 20000
    td = policy(batch(n))
    for rule, p in expected.items():
        freq = (td["transfer_rule"] == rule).float().mean().item()
        assert abs(freq - p) <= 4 * math.sqrt(p * (1 - p) / n) + 1e-9, (rule, freq, p)
    chosen = td["action"]
    assert bool((chosen[td["transfer_rule"] == EXPERT] == 0).all())
    assert bool((chosen[td["transfer_rule"] == STUDENT] == 1).all())


def test_beta0_one_at_t0_gives_only_expert_actions():
    policy, _ = three_rule(0, beta0=1.0)
    td = policy(batch(5000))
    assert bool((td["transfer_rule"] == EXPERT).all()) and bool((td["action"] == 0).all())


def test_deterministic_mode_uses_only_the_student():
    policy, _ = three_rule(0, beta0=1.0)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td = policy(batch(1000))
    assert bool((td["transfer_rule"] == STUDENT).all()) and bool((td["action"] == 1).all())


def test_schedule_state_survives_state_dict_and_the_expert_is_not_saved():
    _, module = three_rule(700)
    state = module.state_dict()
    assert set(state) == {"t"}  # the expert's weights stay in its own checkpoint
    _, fresh = three_rule(0)
    fresh.load_state_dict(state)
    assert fresh.p_expert == pytest.approx(module.p_expert) and int(fresh.t) == 700
    assert all(not p.requires_grad for p in module.expert.parameters())


def test_epsilon_schedules():
    assert epsilon(0, 1.0, 0.05, 100) == 1.0
    assert epsilon(50, 1.0, 0.05, 100) == pytest.approx(0.525)
    assert epsilon(500, 1.0, 0.05, 100) == pytest.approx(0.05)
    assert epsilon(100, 1.0, 0.05, 100, "exponential") == pytest.approx(0.05 + 0.95 / 100)
    with pytest.raises(ValueError, match="valid schedules are linear, exponential"):
        epsilon(0, 1.0, 0.05, 100, "cosine")


@pytest.mark.parametrize("encoder,fourier,out_layers,interactions", [
    ("attention", 0, 1, 0), ("pair_attention", 0, 1, 0), ("attention", 4, 2, 0), ("attention", 0, 1, 2)])
def test_ego_attention_ignores_row_order_and_absent_rows(encoder, fourier, out_layers, interactions):
    qnet = make_qnet("dueling", (15, 5), 3, [32, 32], encoder=encoder, fourier=fourier, out_layers=out_layers,
                     interactions=interactions)
    obs = torch.rand(6, 15, 5)
    obs[..., 0] = (torch.rand(6, 15) > 0.4).float()
    obs[:, 0, 0] = 1.0
    q = qnet(TensorDict({"observation": obs}, [6]))["action_value"]
    order = torch.cat([torch.tensor([0]), torch.randperm(14) + 1])  # the ego row stays first
    shuffled = qnet(TensorDict({"observation": obs[:, order]}, [6]))["action_value"]
    torch.testing.assert_close(shuffled, q)
    noise = obs.clone()
    absent = noise[..., 0] < 0.5
    noise[..., 1:][absent] = torch.rand(int(absent.sum()), 4)  # whatever an absent row holds
    torch.testing.assert_close(qnet(TensorDict({"observation": noise}, [6]))["action_value"], q)
    present = obs.clone()
    present[:, 1:, 1:] += 0.5 * obs[:, 1:, :1]  # move every present vehicle: the values change
    assert not torch.allclose(qnet(TensorDict({"observation": present}, [6]))["action_value"], q)


def test_fourier_rows_keep_the_row_and_add_octaves_of_each_feature_but_presence():
    rows = torch.tensor([[[1.0, 0.25, -0.5]]])
    got = fourier_rows(rows, 2)
    assert got.shape == (1, 1, 3 + 2 * 2 * 2)
    torch.testing.assert_close(got[..., :3], rows)
    angles = torch.tensor([0.25 * math.pi, 0.5 * math.pi, -0.5 * math.pi, -math.pi])  # feature-major, octave-minor
    torch.testing.assert_close(got[0, 0, 3:], torch.cat([torch.sin(angles), torch.cos(angles)]))
    assert fourier_rows(rows, 0) is rows


def test_net_config_reads_older_checkpoints_with_the_defaults():
    old = {"name": "dueling", "num_cells": [64], "encoder": "attention"}  # before embed, heads, fourier, out_layers
    assert net_config(old) == {"algo": "dueling", "num_cells": [64], "encoder": "attention", "embed": 64, "heads": 2,
                               "fourier": 0, "out_layers": 1, "interactions": 0}
    # the zoo's agents were saved before any of those keys: they load into the network net_config builds
    zoo = torch.load(REPO / "trl_torchrl" / "zoo" / "left_dueling_attention.pt", weights_only=False)
    assert "fourier" not in zoo["config"]["algo"]
    qnet = make_qnet(obs_shape=zoo["specs"]["observation_shape"], n_actions=zoo["specs"]["n_actions"],
                     **net_config(zoo["config"]["algo"]))
    qnet.load_state_dict(zoo["qnet"])  # strict: every name and shape as saved


def test_the_mlp_refuses_the_attention_encoders_settings():
    with pytest.raises(ValueError, match="embed, interactions shape the attention encoders"):
        make_qnet("dqn", (15, 5), 3, encoder="mlp", embed=32, interactions=1)


def test_unknown_encoder_is_rejected():
    with pytest.raises(ValueError, match="valid encoders are mlp, attention, pair_attention"):
        make_qnet("dqn", (15, 5), 3, encoder="transformer")
