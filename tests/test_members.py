"""K members in one process (train.seeds): the stacked learner computes what the single-run learner computes, members
are independent bit for bit, and each member's directory is an ordinary run."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import pytest
import torch
from conftest import REPO
from hydra import compose, initialize_config_dir
from tensordict import TensorDict

from trl_torchrl import checkpoint
from trl_torchrl import train as train_module
from trl_torchrl.builders import build_buffer, build_env, build_loss, build_policy
from trl_torchrl.config import ConfigError
from trl_torchrl.evaluation import checkpoint_episodes, summarize
from trl_torchrl.learn.replay import StackedReplay
from trl_torchrl.learn.stacked import StackedDQN, UpdateConfig
from trl_torchrl.learn.update import scheduled_lr
from trl_torchrl.modules import make_qnet
from trl_torchrl.modules.qnets import ENCODERS
from trl_torchrl.modules.stacked import functional_qnet, member_state, stack_qnets
from trl_torchrl.runs import ExpertError, read_eval
from trl_torchrl.train import train
from trl_torchrl.transfer import online_weights

# 8 scenes per member, 5 s episodes: a few dozen episodes in seconds
SMALL = ["env.backend=batched", "env.batch_size=8", "env.duration=5", "train.episodes=24", "algo.warmup_steps=16",
         "train.eval_every=12", "train.eval_episodes=4", "train.final_eval_episodes=4", "train.checkpoint_every=8",
         "train.eval_backend=batched", "train.progress=false", "algo.batch_size=16", "algo.target_period=16",
         "algo.compile=false"]  # compiling takes longer than these runs; tested on its own below


def composed(*overrides: str):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def run_members(runs: Path, seeds: list[int], *overrides: str) -> dict:
    cfg = composed(f"runs_dir={runs}", f"train.seeds=[{','.join(map(str, seeds))}]", *SMALL, *overrides)
    job = runs / "job"
    return train(cfg, job)


def rows(path: Path) -> list[dict]:
    with path.open() as f:
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in csv.DictReader(f)]


def same_tensors(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same_tensors(a[k], b[k]) for k in a)
    if isinstance(a, torch.Tensor):
        return torch.equal(a, b)
    return True  # non-tensor entries (config, paths, times) are compared elsewhere


@pytest.mark.parametrize("algo,encoder,embed,heads,fourier,out_layers,interactions", [
    ("dqn", "mlp", 64, 2, 0, 1, 0), ("dqn", "attention", 64, 2, 0, 1, 0), ("dueling", "mlp", 64, 2, 0, 1, 0),
    ("dueling", "attention", 64, 2, 0, 1, 0), ("dueling", "attention", 32, 4, 0, 1, 0),
    ("dueling", "pair_attention", 32, 2, 0, 1, 0), ("dueling", "attention", 32, 2, 3, 1, 0),
    ("dqn", "attention", 32, 2, 0, 3, 0), ("dueling", "pair_attention", 32, 2, 2, 2, 0),
    ("dueling", "attention", 32, 2, 0, 1, 2), ("dqn", "pair_attention", 32, 4, 2, 2, 1),
    *[(algo, encoder, 64, 2, 0, 1, 0) for algo in ("dqn", "dueling") for encoder in ENCODERS]])  # a new encoder too
def test_functional_forward_is_the_modules_forward(algo, encoder, embed, heads, fourier, out_layers, interactions):
    torch.manual_seed(0)
    qnets = [make_qnet(algo, (15, 6), 3, [32, 32], encoder, embed, heads, fourier, out_layers, interactions)
             for _ in range(3)]
    obs = torch.randn(3, 7, 15, 6)
    obs[..., 0] = (torch.rand(3, 7, 15) > 0.4).float()
    want = torch.stack([q(TensorDict(observation=obs[i], batch_size=[7]))["action_value"] for i, q in enumerate(qnets)])
    got = torch.vmap(functional_qnet(algo, encoder, heads))(stack_qnets(qnets), obs)  # fourier: read off the weights
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)


def test_an_encoder_without_a_functional_twin_is_named_at_build():
    with pytest.raises(ValueError, match="encoder 'deepset' has no functional twin: write its trunk beside"):
        functional_qnet("dueling", "deepset")


def _batch_from(buffer_sample) -> dict:
    nxt = buffer_sample["next"]
    return {"observation": buffer_sample["observation"][None], "action": buffer_sample["action"][None],
            "next_observation": nxt["observation"][None], "reward": nxt["reward"].squeeze(-1)[None],
            "terminated": nxt["terminated"].squeeze(-1).float()[None]}


@pytest.mark.parametrize("double_dqn,lr_end", [(False, None), (True, None), (False, 1e-4)])
def test_stacked_update_is_the_single_run_update(double_dqn, lr_end):
    """Seven updates of the stacked learner (K=1) on the same batches as DQNLoss + clip + Adam + HardUpdate: the
    losses after the copies (on the 3rd and 6th update) show that the copies come when HardUpdate makes them; with
    a learning-rate decay (over 4 updates), the single run's schedule is the stacked one's."""
    cfg = composed("env.backend=batched", "algo.target_period=2", f"algo.double_dqn={str(double_dqn).lower()}",
                   "algo.grad_clip=0.5", "algo.batch_size=16", f"algo.lr_end={lr_end or 'null'}",
                   "algo.lr_decay_updates=4")
    env = build_env(cfg, 0, 16, "batched")
    data = env.rollout(6, break_when_any_done=False).reshape(-1)
    torch.manual_seed(0)
    qnet, greedy, _, _ = build_policy(cfg, env, None, None, torch.device("cpu"))
    loss, updater = build_loss(cfg, greedy, env)
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.algo.lr)
    a = cfg.algo
    learner = StackedDQN(functional_qnet(a.name, a.encoder), stack_qnets([qnet]),
                         UpdateConfig(gamma=a.gamma, lr=a.lr, loss=a.loss, double_dqn=a.double_dqn,
                                      grad_clip=a.grad_clip, target_period=a.target_period, lr_end=a.lr_end,
                                      lr_decay_updates=a.lr_decay_updates))
    buffer = build_buffer(cfg, torch.device("cpu"))
    buffer.extend(data)
    for i in range(7):
        sample = buffer.sample()
        want = loss(sample)["loss"]
        optim.zero_grad()
        want.backward()
        torch.nn.utils.clip_grad_norm_(loss.parameters(), cfg.algo.grad_clip)
        for group in optim.param_groups:
            group["lr"] = scheduled_lr(a.lr, a.lr_end, a.lr_decay_updates, i + 1)
        optim.step()
        updater.step()
        got, _ = learner.update(_batch_from(sample))
        torch.testing.assert_close(got[0], want.detach(), rtol=1e-4, atol=1e-5)
    for name, p in qnet.state_dict().items():
        torch.testing.assert_close(learner.params[name][0], p, rtol=1e-4, atol=1e-5)


def test_compiled_update_agrees_with_eager():
    torch.manual_seed(0)
    qnets = [make_qnet("dqn", (15, 6), 3, [16], "mlp") for _ in range(2)]
    ucfg = UpdateConfig(gamma=0.9, lr=1e-3, target_period=2)
    eager = StackedDQN(functional_qnet("dqn", "mlp"), stack_qnets(qnets), ucfg)
    compiled = StackedDQN(functional_qnet("dqn", "mlp"), stack_qnets(qnets), ucfg, compile=True)
    gens = [torch.Generator().manual_seed(s) for s in range(2)]
    replay = StackedReplay(2, 64, 8, gens)
    replay.extend({"observation": torch.randn(2, 32, 15, 6), "action": torch.randint(3, (2, 32)),
                   "next_observation": torch.randn(2, 32, 15, 6), "reward": torch.randn(2, 32),
                   "terminated": (torch.rand(2, 32) < 0.2).float()})
    for _ in range(3):
        batch = replay.sample()
        torch.testing.assert_close(compiled.update(batch)[0], eager.update(batch)[0], rtol=1e-5, atol=1e-6)
    assert compiled.compile_seconds is not None  # it did compile (no fallback)
    for name in eager.params:
        torch.testing.assert_close(compiled.params[name], eager.params[name], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("n_steps", [1, 3])
def test_cached_target_values_learn_as_the_target_network(n_steps):
    """The replay's cached target values (refreshed at each hard copy) give the updates that computing the target
    network's values on every sample gives, across several copies."""
    torch.manual_seed(0)
    qnets = [make_qnet("dueling", (15, 6), 3, [16], "attention") for _ in range(2)]
    ucfg = UpdateConfig(gamma=0.9, lr=1e-3, target_period=3)
    learners = [StackedDQN(functional_qnet("dueling", "attention"), stack_qnets(qnets), ucfg, cache_targets=c)
                for c in (True, False)]
    assert learners[0].caches_targets and not learners[1].caches_targets
    replays = [StackedReplay(2, 96, 8, [torch.Generator().manual_seed(s) for s in range(2)], n_steps=n_steps,
                             gamma=0.9) for _ in learners]
    g = torch.Generator().manual_seed(1)
    for _ in range(4):  # transitions in, updates, a copy every 4th update: the cache must follow the target
        batch = {"observation": torch.randn(2, 8, 15, 6, generator=g), "action": torch.randint(3, (2, 8), generator=g),
                 "next_observation": torch.randn(2, 8, 15, 6, generator=g), "reward": torch.randn(2, 8, generator=g),
                 "terminated": (torch.rand(2, 8, generator=g) < 0.2).float(),
                 "done": (torch.rand(2, 8, generator=g) < 0.3).float()}
        losses = [learner.learn(replay, 5)[0] if learner.store(replay, batch) is None else None
                  for learner, replay in zip(learners, replays)]
        torch.testing.assert_close(torch.stack(losses[0]), torch.stack(losses[1]), rtol=1e-5, atol=1e-6)
    assert "next_value" in replays[0].storage and "next_value" not in replays[1].storage
    torch.testing.assert_close(learners[0].flat, learners[1].flat, rtol=1e-5, atol=1e-6)


def test_a_replay_saved_without_cached_values_gets_them_when_restored():
    """A checkpoint's replay from before the cache (no `next_value`): the first transitions stored after the restore
    bring the cache for everything stored, as the target network gives it."""
    torch.manual_seed(0)
    qnets = [make_qnet("dqn", (15, 6), 3, [16], "mlp") for _ in range(2)]
    learner = StackedDQN(functional_qnet("dqn", "mlp"), stack_qnets(qnets), UpdateConfig(gamma=0.9, lr=1e-3))
    g = torch.Generator().manual_seed(1)

    def batch():
        return {"observation": torch.randn(2, 8, 15, 6, generator=g), "action": torch.randint(3, (2, 8), generator=g),
                "next_observation": torch.randn(2, 8, 15, 6, generator=g), "reward": torch.randn(2, 8, generator=g),
                "terminated": torch.zeros(2, 8)}

    old = StackedReplay(2, 64, 8, [torch.Generator().manual_seed(s) for s in range(2)])
    old.extend(batch())  # written as before the cache: no next_value
    restored = StackedReplay(2, 64, 8, [torch.Generator().manual_seed(s) for s in range(2)])
    for k in range(2):
        restored.load_member_state_dict(k, old.member_state_dict(k))
    learner.store(restored, batch())
    learner.learn(restored, 2)
    stored = restored.storage["next_observation"][:, :restored.size]
    torch.testing.assert_close(restored.storage["next_value"][:, :restored.size], learner.target_values(stored))


def test_compile_failure_falls_back_to_eager_with_one_warning(monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise RuntimeError("no compiler here\nsecond line")

    monkeypatch.setattr(torch, "compile", broken)
    qnets = [make_qnet("dqn", (15, 6), 3, [16], "mlp")]
    learner = StackedDQN(functional_qnet("dqn", "mlp"), stack_qnets(qnets), UpdateConfig(gamma=0.9, lr=1e-3),
                         compile=True)
    batch = {"observation": torch.randn(1, 4, 15, 6), "action": torch.zeros(1, 4, dtype=torch.int64),
             "next_observation": torch.randn(1, 4, 15, 6), "reward": torch.zeros(1, 4), "terminated": torch.zeros(1, 4)}
    loss, _ = learner.update(batch)
    assert torch.isfinite(loss).all() and learner.compile_seconds is None
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "algo.compile=false" in err[0] and "no compiler here" in err[0]


@pytest.mark.parametrize("chosen", [None, "default", "mine"])
def test_a_forced_cpu_capability_compiles_into_its_own_cache(monkeypatch, tmp_path, chosen):
    from torch._inductor.runtime.cache_dir_utils import default_cache_dir

    from trl_torchrl.learn.stacked import _cache_per_capability

    default = os.path.abspath(default_cache_dir())
    given = {None: None, "default": default, "mine": str(tmp_path)}[chosen]
    monkeypatch.setenv("ATEN_CPU_CAPABILITY", "AVX2")
    if given is None:
        monkeypatch.delenv("TORCHINDUCTOR_CACHE_DIR", raising=False)
    else:
        monkeypatch.setenv("TORCHINDUCTOR_CACHE_DIR", given)
    _cache_per_capability()
    # the default (what importing torch._inductor sets) gives way; a directory the user chose stays
    assert os.environ["TORCHINDUCTOR_CACHE_DIR"] == (str(tmp_path) if chosen == "mine" else default + "_avx2")
    monkeypatch.delenv("ATEN_CPU_CAPABILITY")
    monkeypatch.setenv("TORCHINDUCTOR_CACHE_DIR", default)
    _cache_per_capability()
    assert os.environ["TORCHINDUCTOR_CACHE_DIR"] == default


def test_members_are_independent_bit_for_bit(tmp_path):
    """Member seed 0 trains the same beside seed 1 as beside seed 2: its rows and checkpoints are identical."""
    run_members(tmp_path / "a", [0, 1])
    run_members(tmp_path / "b", [0, 2])
    a, b = tmp_path / "a" / "left_dueling_scratch_seed0", tmp_path / "b" / "left_dueling_scratch_seed0"
    assert rows(a / "episodes.csv") == rows(b / "episodes.csv") and len(rows(a / "episodes.csv")) >= 24
    for name in ("last.pt", "best.pt"):
        assert same_tensors(checkpoint.load(a / "checkpoints" / name), checkpoint.load(b / "checkpoints" / name)), name
    # and the other member is another run
    assert rows(tmp_path / "a" / "left_dueling_scratch_seed1" / "episodes.csv") != rows(b / "episodes.csv")


def test_member_directories_are_ordinary_runs(tmp_path):
    from trl_torchrl.evaluation import evaluate_checkpoint
    from trl_torchrl.report.runs import load_runs
    from trl_torchrl.runs import ExpertError, find_expert

    finals = run_members(tmp_path, [3, 4])
    assert sorted(finals) == [3, 4]
    runs, _notes = load_runs(tmp_path)
    assert sorted(r.seed for r in runs) == [3, 4]
    for seed in (3, 4):
        d = tmp_path / f"left_dueling_scratch_seed{seed}"
        meta = json.loads((d / "run.json").read_text())
        assert meta["status"] == "finished" and meta["seed"] == seed and meta["config"]["seed"] == seed
        assert json.loads((d / "eval.json").read_text()) == finals[seed]
        assert (d / "config.yaml").is_file()
        assert find_expert(tmp_path, "left", "dueling", seed) == d / "checkpoints" / "best.pt"
        assert find_expert(tmp_path, "left", "dueling", seed, "v0") == d / "checkpoints" / "best.pt"
    with pytest.raises(ExpertError, match=r"task 'left' \(v2\)"):  # v0 runs are no experts for a v2 student
        find_expert(tmp_path, "left", "dueling", 3, "v2")
    m = evaluate_checkpoint(tmp_path / "left_dueling_scratch_seed3" / "checkpoints" / "best.pt", "left", 2)
    assert m["episodes"] == 2 and m["trained_on"] == "left"
    # a rerun of the finished job has nothing to do
    assert run_members(tmp_path, [3, 4]) == {}


def test_transfer_members_each_get_the_expert_of_their_seed(tmp_path):
    experts = tmp_path / "experts"
    run_members(experts, [0, 1], "task=straight")
    run_members(tmp_path / "tl", [0, 1], "transfer.source=straight", f"transfer.experts_dir={experts}",
                "transfer.init=expert")
    for seed in (0, 1):
        meta = json.loads((tmp_path / "tl" / f"left_dueling_tl-straight-init_seed{seed}" / "run.json").read_text())
        assert meta["transfer"]["expert"]["path"] == str(
            (experts / f"straight_dueling_scratch_seed{seed}" / "checkpoints" / "best.pt").resolve())


class Stop(Exception):
    """A kill right after a checkpoint write."""


def stop_after_checkpoint(monkeypatch, episodes: int = 0) -> None:
    """Kill the next K-run right after the first group checkpoint written at `episodes` or more."""
    save_group = train_module.MemberJob.save_group

    def save_then_stop(job, members):
        save_group(job, members)
        if members[0].c["episodes"] >= episodes:
            raise Stop

    monkeypatch.setattr(train_module.MemberJob, "save_group", save_then_stop)


@pytest.mark.parametrize("replay,average,retry,compile", [
    ("uniform", "null", 0, False), ("prioritized", "null", 0, False), ("uniform", "0.9", 0, False),
    ("uniform", "null", 0.5, False),
    ("uniform", "null", 0, True)])  # the default: compiled and eager values round apart, so when each runs matters
def test_stopped_members_resume_as_if_never_stopped(tmp_path, monkeypatch, capsys, replay, average, retry, compile):
    """A K-run stopped part-way continues from its members' last checkpoints (written together) exactly where it
    stopped: episodes in flight, replay (and its priorities), networks, exploration and scene streams (and the
    replays of failed scenes due), so every member's episodes.csv, final network and evaluation equal those of an
    uninterrupted run (with a weight average: its average too; compiled: its compiled update and target values)."""
    replay = (f"algo.replay={replay}", f"algo.average={average}", f"train.retry_failed={retry}",
              f"algo.compile={str(compile).lower()}")
    run_members(tmp_path / "whole", [0, 1], "train.episodes=40", *replay)
    compiled = [capsys.readouterr()]
    stop_after_checkpoint(monkeypatch, episodes=16)  # the second checkpoint: some episodes are in flight
    with pytest.raises(Stop):
        run_members(tmp_path / "parts", [0, 1], "train.episodes=40", *replay)
    compiled.append(capsys.readouterr())
    monkeypatch.undo()
    stopped = {s: checkpoint.load(tmp_path / "parts" / f"left_dueling_scratch_seed{s}" / "checkpoints" / "last.pt")
               for s in (0, 1)}
    assert all(0 < c["counters"]["episodes"] < 40 for c in stopped.values())
    assert any(bool((c["carrier"]["step_count"] > 0).any()) for c in stopped.values())
    finals = run_members(tmp_path / "parts", [0, 1], "train.episodes=40", "train.resume=true", *replay)
    assert sorted(finals) == [0, 1]
    if compile:  # both compiled, neither fell back to eager (where both would, the test would prove nothing)
        compiled.append(capsys.readouterr())
        assert all("compiled the stacked update of 2 members" in c.out and "compile=true failed" not in c.err
                   for c in compiled), compiled
    for seed in (0, 1):
        name = f"left_dueling_scratch_seed{seed}"
        parts = rows(tmp_path / "parts" / name / "episodes.csv")
        assert len(parts) >= 40 and parts == rows(tmp_path / "whole" / name / "episodes.csv")
        a, b = (checkpoint.load(tmp_path / d / name / "checkpoints" / "last.pt") for d in ("parts", "whole"))
        assert same_tensors(a["qnet"], b["qnet"]) and same_tensors(a["learner"], b["learner"])
        assert (a["learner"]["step"], a["learner"]["updates"]) == (b["learner"]["step"], b["learner"]["updates"])
        assert {**a["counters"], "wall_time": 0} == {**b["counters"], "wall_time": 0}
        assert a["counters"]["episodes"] == len(parts)
        assert finals[seed]["success_rate"] == read_eval(tmp_path / "whole" / name)["success_rate"]


def test_weight_average_is_what_evaluates_and_is_saved_while_the_online_net_learns(tmp_path):
    """algo.average changes no step of training (episodes and online network as without it); the final evaluation,
    best.pt and last.pt's qnet are the average's, and eval.json's `online` is the run without it's evaluation."""
    plain = run_members(tmp_path / "plain", [0], "train.episodes=40", "train.eval_every=0")
    averaged = run_members(tmp_path / "avg", [0], "train.episodes=40", "train.eval_every=0", "algo.average=0.9")
    name = "left_dueling_scratch_seed0"
    assert rows(tmp_path / "avg" / name / "episodes.csv") == rows(tmp_path / "plain" / name / "episodes.csv")
    a, p = (checkpoint.load(tmp_path / d / name / "checkpoints" / "last.pt") for d in ("avg", "plain"))
    assert torch.equal(a["learner"]["params"], p["learner"]["params"])
    flat = torch.cat([a["qnet"][n].reshape(-1) for n in a["learner"]["names"]])
    assert torch.equal(flat, a["learner"]["average"]) and not torch.equal(flat, a["learner"]["params"])
    best = checkpoint.load(tmp_path / "avg" / name / "checkpoints" / "best.pt")  # written by the final evaluation
    assert same_tensors(best["qnet"], a["qnet"]) and best["eval"]["success_rate"] == averaged[0]["success_rate"]
    assert averaged[0]["online"] == {k: v for k, v in plain[0].items() if k in averaged[0]["online"]}
    assert "online" not in plain[0]
    # `evaluate --online` plays last.pt's online network: the final evaluation's `online`, on the same scenes
    last = tmp_path / "avg" / name / "checkpoints" / "last.pt"
    online = summarize(checkpoint_episodes(last, "left", 4, "batched", online=True)[0])
    assert online == {k: v for k, v in averaged[0]["online"].items() if k in online}
    assert summarize(checkpoint_episodes(last, "left", 4, "batched")[0])["success_rate"] == averaged[0]["success_rate"]
    assert same_tensors(online_weights(a, last), p["qnet"])  # training is that of the run without the average
    with pytest.raises(ExpertError, match="drop --online"):
        checkpoint_episodes(tmp_path / "plain" / name / "checkpoints" / "last.pt", "left", 4, "batched", online=True)


def test_weight_average_is_the_exponential_moving_average_of_the_updates():
    """After n updates the average is d^n w_0 + (1 - d) sum_i d^(n-i) w_i, the weights w_i after update i."""
    torch.manual_seed(0)
    qnets = [make_qnet("dqn", (15, 6), 3, [16], "mlp") for _ in range(2)]
    learner = StackedDQN(functional_qnet("dqn", "mlp"), stack_qnets(qnets),
                         UpdateConfig(gamma=0.9, lr=1e-2, target_period=2, average=0.8))
    assert learner.eval_params.keys() == learner.params.keys()
    replay = StackedReplay(2, 64, 8, [torch.Generator().manual_seed(s) for s in range(2)])
    replay.extend({"observation": torch.randn(2, 32, 15, 6), "action": torch.randint(3, (2, 32)),
                   "next_observation": torch.randn(2, 32, 15, 6), "reward": torch.randn(2, 32),
                   "terminated": torch.zeros(2, 32)})
    weights = [learner.flat.clone()]
    for _ in range(5):
        learner.update(replay.sample())
        weights.append(learner.flat.clone())
    d, n = 0.8, 5
    want = d ** n * weights[0] + sum((1 - d) * d ** (n - i) * weights[i] for i in range(1, n + 1))
    torch.testing.assert_close(learner.average, want)
    for name, value in learner.eval_params.items():
        torch.testing.assert_close(value, learner.layout.unflatten(want)[name])


def test_checkpoints_without_scene_states_still_resume(tmp_path, monkeypatch):
    """last.pt files written before scene states were saved resume on fresh scene streams: the members finish their
    budget and keep what was written before the stop."""
    stop_after_checkpoint(monkeypatch)
    with pytest.raises(Stop):
        run_members(tmp_path, [0, 1], "train.episodes=24")
    monkeypatch.undo()
    before = {}
    for seed in (0, 1):
        run = tmp_path / f"left_dueling_scratch_seed{seed}"
        ckpt = checkpoint.load(run / "checkpoints" / "last.pt")
        for key in ("scenes", "carrier", "tracker"):
            del ckpt[key]
        checkpoint.save(run / "checkpoints" / "last.pt", ckpt)
        before[seed] = rows(run / "episodes.csv")[:ckpt["counters"]["episodes"]]
    finals = run_members(tmp_path, [0, 1], "train.episodes=24", "train.resume=true")
    assert sorted(finals) == [0, 1]
    for seed in (0, 1):
        after = rows(tmp_path / f"left_dueling_scratch_seed{seed}" / "episodes.csv")
        assert len(after) >= 24 and after[:len(before[seed])] == before[seed]


def test_bad_member_inputs(tmp_path):
    with pytest.raises(ConfigError, match="env.backend=batched"):
        train(composed(f"runs_dir={tmp_path}", "env.backend=highway", "train.seeds=[0,1]"), tmp_path / "job")
    with pytest.raises(ConfigError, match="more than once"):
        train(composed(f"runs_dir={tmp_path}", "train.seeds=[0,0]", *SMALL), tmp_path / "job")



def test_member_state_round_trips():
    qnets = [make_qnet("dqn", (15, 6), 3, [16], "mlp") for _ in range(2)]
    stacked = stack_qnets(qnets)
    fresh = make_qnet("dqn", (15, 6), 3, [16], "mlp")
    fresh.load_state_dict(member_state(stacked, 1))
    assert same_tensors(fresh.state_dict(), qnets[1].state_dict())



def test_each_member_is_its_own_wandb_run(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_SILENT", "true")
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    run_members(tmp_path, [0, 1], "logger=wandb", "train.episodes=8")
    for seed in (0, 1):
        runs = list((tmp_path / f"left_dueling_scratch_seed{seed}" / "wandb").glob("offline-run-*"))
        assert len(runs) == 1, f"seed {seed}: {runs}"


def test_members_of_the_papers_mlp_dqn(tmp_path):
    finals = run_members(tmp_path, [0, 1], "recipe=paper", "algo=dqn", "train.episodes=8")
    assert sorted(finals) == [0, 1]
    best = checkpoint.load(tmp_path / "left_dqn_scratch_seed1" / "checkpoints" / "best.pt")
    assert best["config"]["algo"]["encoder"] == "mlp" and best["config"]["algo"]["name"] == "dqn"
