"""Train DQN / dueling DQN on a driving task, optionally guided by an expert from another task.

    python -m trl_torchrl.train task=left algo=dueling
    python -m trl_torchrl.train task=left transfer.source=straight
    python -m trl_torchrl.train task=left 'train.seeds=[0,1,2,3,4,5,6,7,8,9]' env.backend=batched env.batch_size=64

Builders (`builders.py`) turn the config into components; `train` is the one explicit loop where they meet:
collector -> replay buffer -> DQN loss -> Adam -> target update -> exploration schedule -> metrics / checkpoints.
With `train.seeds`, `train_members` (below; its stacked networks in `learn/members.py`) runs the same loop for K
seeds at once.
"""

from __future__ import annotations

import logging
import os
import random
import sys
import threading
import time
import warnings
from dataclasses import dataclass, field
from datetime import datetime, timezone
from functools import partial
from pathlib import Path
from typing import Any, NoReturn

import hydra
import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.errors import CompactHydraException
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf
from torchrl.envs import EnvBase
from torchrl.objectives import HardUpdate
from tqdm import tqdm

from trl_torchrl import checkpoint
from trl_torchrl.builders import (build_average, build_buffer, build_collector, build_env, build_expert,
                                  build_exploration, build_logger, build_loss, build_policy, build_video, check_init,
                                  close_logger, env_maker, logger_state, resolve_device)
from trl_torchrl.config import ConfigError, override_error, register, scenes, validate
from trl_torchrl.errors import fail, interrupted
from trl_torchrl.launchers import requested_extra_error
from trl_torchrl.learn.checkpointer import Checkpointer, rng_state, set_rng_state
from trl_torchrl.learn.episodes import EpisodeTracker, Speed, log_episode
from trl_torchrl.evaluation import EVAL_SEED, summarize
from trl_torchrl.learn.evaluator import EvalEnvs, Evaluator
from trl_torchrl.learn.members import StackedPolicy, build_stacked_learner, member_qnet
from trl_torchrl.learn.replay import StackedReplay, member_batch
from trl_torchrl.learn.update import Learner, replay_batch, scheduled_lr
from trl_torchrl.learn.progress import EvalLines, Progress, eval_line
from trl_torchrl.modules import make_greedy_policy
from trl_torchrl.modules.stacked import member_state
from trl_torchrl.runs import (ExpertError, RunDir, budget_reached, common_resume_point, plan,
                              platform_record, read_eval, register_resolvers, remove_refused, resumed_stream_seed,
                              run_name, write_group)
from trl_torchrl.transfer import env_specs

register_resolvers()
register()
# Installed packages carry the configs inside (pyproject maps conf/ to trl_torchrl/conf); a checkout has conf/.
_PACKAGED_CONF = Path(__file__).parent / "conf"
CONFIG_PATH = str(_PACKAGED_CONF if _PACKAGED_CONF.is_dir() else Path(__file__).parent.parent / "conf")
# conf/hydra/launcher/{ray,submitit_*}.yaml share their plugin's config name on purpose: Hydra validates them
# against the plugin's schema when it is installed, and they still compose when it is not (launchers.py then names
# the extra). Hydra 1.3 warns about that match as deprecated; it is the intended behaviour here.
warnings.filterwarnings("ignore", message=r"(?s).*is validated against ConfigStore schema with the same name")


def seed_everything(seed: int, device: torch.device) -> None:
    if device.type == "cpu":
        # The Q-net is tiny: extra intra-op threads only spin and take the core from the simulator (and from a
        # second run beside this one).
        torch.set_num_threads(1)
    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)


def new_counters() -> dict[str, Any]:
    return {"frames": 0, "episodes": 0, "updates": 0, "best_success": -1.0, "best_return": -float("inf"),
            "wall_time": 0.0}


def progress_bar(cfg: DictConfig, c: dict[str, Any]) -> Progress:
    by_frames = cfg.train.frames > 0
    return Progress(cfg.train.frames if by_frames else cfg.train.episodes, c["frames" if by_frames else "episodes"],
                    by_frames, cfg.train.progress)


def run_meta(cfg: DictConfig, source: str | None, expert_record: dict | None, ckpt: dict | None) -> dict[str, Any]:
    """What run.json records about a run (besides its status)."""
    return {"task": cfg.task.name, "algo": cfg.algo.name, "seed": cfg.seed,
            "transfer": {"source": source, "init": cfg.transfer.init, "expert": expert_record},
            "started_at": (ckpt or {}).get("started_at", datetime.now(timezone.utc).isoformat()),
            "platform": platform_record(), "config": OmegaConf.to_container(cfg, resolve=True)}


def final_eval(cfg: DictConfig, evaluator: Evaluator, c: dict[str, Any], source: str | None) -> dict[str, Any]:
    if cfg.train.eval_backend == "highway":  # a minute or more with the bar standing still: say what it is
        tqdm.write(f"seed {cfg.seed}: final evaluation, {cfg.train.final_eval_episodes} greedy episodes in "
                   "highway-env", file=sys.stderr)
    final = evaluator(cfg.train.final_eval_episodes, c, final=True)
    final.update(task=cfg.task.name, algo=cfg.algo.name, seed=cfg.seed, source=source, train_episodes=c["episodes"],
                 train_frames=c["frames"], eval_seed=EVAL_SEED, eval_backend=cfg.train.eval_backend)
    return final


def finish_line(run: RunDir, c: dict[str, Any], final: dict[str, Any]) -> str:
    return (f"finished {run.name}: {c['episodes']} episodes, {c['frames']} steps; eval success "
            f"{final['success_rate']:.2f} (no collision {final['no_collision_rate']:.2f}) over "
            f"{final['episodes']} episodes -> {run.path}")


def single_plan(cfg: DictConfig, run: RunDir, in_sweep: bool, device: torch.device):
    """The run directory's plan for a single (highway-env) run."""
    return plan(run, OmegaConf.to_container(cfg, resolve=True), cfg.train.resume, in_sweep, map_location=device)


def restore_single(cfg: DictConfig, ckpt: dict, ckpts: Checkpointer, updater, env, c: dict, workers: int) -> int:
    """Load a single run's state from its last checkpoint; returns the seed of the scene stream to go on with."""
    ckpts.restore(ckpt)
    if isinstance(updater, HardUpdate):
        updater.counter = ckpt["updater_counter"]
    c.update(ckpt["counters"])
    stream_seed = resumed_stream_seed(cfg.seed, c["episodes"])
    if workers == 1:  # exact: the next training episode replays the scene it would have had
        env.base_env.episodes_started = c["episodes"]
    elif cfg.env.collector != "async":  # approximate: fresh scene streams, episodes in flight are dropped
        env.set_seed(stream_seed)
    return stream_seed


@dataclass
class SingleRun:
    """A single run's components (`build_single`): what the loop steps, logs and checkpoints."""
    cfg: DictConfig
    run: RunDir
    c: dict
    meta: dict
    specs: dict
    expert_record: dict | None
    eval_env: EnvBase
    greedy: Any
    eval_greedy: Any  # the greedy policy evaluated: over the weights' average where one is kept (algo.average)
    exploration: Any  # modules.TransferExploration
    learner: Learner
    collector: Any
    logger: Any
    episode_log: Any  # runs.EpisodeLog
    checkpointer: Checkpointer

    @property
    def source(self) -> str | None:
        return self.meta["transfer"]["source"]

    def best_payload(self) -> dict[str, Any]:
        return {"config": self.meta["config"], "specs": self.specs, "qnet": self.learner.eval_qnet.state_dict(),
                "expert": self.expert_record}

    def save_last(self) -> None:
        online = {} if self.learner.average is None else {"qnet_online": self.learner.qnet.state_dict()}
        self.checkpointer.save(qnet=self.learner.eval_qnet.state_dict(), **online,
                               updater_counter=getattr(self.learner.updater, "counter", 0), counters=dict(self.c),
                               rng=rng_state(), logger=logger_state(self.cfg, self.logger))


def build_single(cfg: DictConfig, run: RunDir, ckpt: dict | None, device: torch.device) -> SingleRun:
    """A single run's components from its config (builders.py), restored from `ckpt` when it resumes, with its run
    directory started. The order of construction is part of a seeded run: each may draw from the global RNG."""
    workers = cfg.env.num_workers  # highway-env processes stepped per collector batch
    eval_env = build_env(cfg, EVAL_SEED, 1)
    asynchronous = cfg.env.collector == "async"
    env = eval_env if asynchronous else build_env(cfg, cfg.seed, workers)  # async: specs only
    expert, expert_record = build_expert(cfg, eval_env, device)
    qnet, greedy, exploration, policy = build_policy(cfg, env, expert, expert_record, device)
    loss, updater = build_loss(cfg, greedy, env)
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.algo.lr)
    buffer = build_buffer(cfg, device)
    average = build_average(cfg, qnet)
    eval_greedy = (greedy if average is None
                   else make_greedy_policy(average.module, env.action_spec_unbatched.to(device)))
    c, specs = new_counters(), env_specs(eval_env, cfg.env.action)
    source = cfg.transfer.source or (expert_record or {}).get("task")  # an explicit checkpoint names its own task
    meta = run_meta(cfg, source, expert_record, ckpt)
    components = {"loss": loss, "optimizer": optim, "buffer": buffer, "exploration": exploration}
    ckpts = Checkpointer(run.last, components if average is None else {**components, "average": average},
                         config=meta["config"], specs=specs, expert=expert_record, started_at=meta["started_at"])
    stream_seed = cfg.seed if ckpt is None else restore_single(cfg, ckpt, ckpts, updater, env, c, workers)
    # the logger first: one that refuses to start (W&B online without credentials) leaves the run unstarted
    logger = build_logger(cfg, run.path, run.name, source, (ckpt or {}).get("logger"),
                          resume_frames=c["frames"] if ckpt is not None else None)
    episode_log = run.start(cfg, meta, c["episodes"] if ckpt is not None else None)
    collector = build_collector(cfg, env, policy, workers, stream_seed, device)
    if ckpt is not None:
        set_rng_state(ckpt["rng"])  # after the collector's construction, which may draw from the RNG
    lr = None if cfg.algo.lr_end is None else partial(scheduled_lr, cfg.algo.lr, cfg.algo.lr_end,
                                                      cfg.algo.lr_decay_updates)
    return SingleRun(cfg, run, c, meta, specs, expert_record, eval_env, greedy, eval_greedy, exploration,
                     Learner(qnet, loss, optim, updater, buffer, cfg.algo.grad_clip, lr, average),
                     collector, logger, episode_log, ckpts)


# -- the loop -----------------------------------------------------------------------------------------------------
def train(cfg: DictConfig, run_dir: Path, in_sweep: bool = False) -> dict[str, Any]:
    """Train one run into `run_dir` (or, with `train.seeds`, K runs beside it). In a sweep (`in_sweep`), a run
    stopped part-way resumes by itself, so that running a stopped sweep again continues it. On the batched backend
    one seed is the one-member case of the stacked learner; this loop, through TorchRL's loss, replay buffer and
    target updater, trains in highway-env."""
    validate(cfg)
    if cfg.train.seeds:
        return train_members(cfg, run_dir, in_sweep)
    if cfg.env.backend == "batched":
        return train_members(cfg, run_dir, in_sweep).get(cfg.seed) or read_eval(run_dir)  # {}: finished before
    device = resolve_device(cfg.device)
    run = RunDir(run_dir)
    todo = single_plan(cfg, run, in_sweep, device)
    if todo.action == "skip":
        return todo.eval
    seed_everything(cfg.seed, device)
    s = build_single(cfg, run, todo.ckpt, device)
    c, exploration, learner = s.c, s.exploration, s.learner
    envs = EvalEnvs("highway", cfg.train.eval_backend, partial(env_maker, cfg, EVAL_SEED), s.eval_env,
                    cfg.train.final_eval_workers)
    evaluator = Evaluator(s.eval_greedy, s.logger, run, s.best_payload, envs, build_video(cfg, EVAL_SEED))
    tracker, speed, bar = EpisodeTracker(c["wall_time"]), Speed(), progress_bar(cfg, c)
    sps = 0.0
    for data in s.collector:
        data = data.reshape(-1)
        c["frames"] += data.numel()
        speed.collected(c["frames"])
        exploration.step(data.numel())
        learner.buffer.extend(replay_batch(data, cfg.algo.bootstrap_timeouts))

        if c["frames"] >= cfg.algo.warmup_steps:
            t0, before = time.perf_counter(), c["updates"]
            tracker.add_updates(*learner.update(cfg.algo.updates_per_step * data.numel(), c))
            speed.updated(time.perf_counter() - t0, c["updates"] - before)

        for row in tracker.finished(data, c, exploration):
            s.episode_log.write(row)
            log_episode(s.logger, row, c["frames"])
            sps = speed.log(s.logger, c["frames"])
            bar.episode(row)
            if cfg.train.eval_every and c["episodes"] % cfg.train.eval_every == 0:
                t0 = time.perf_counter()
                bar.write(eval_line(c["episodes"], evaluator(cfg.train.eval_episodes, c)))
                speed.left_out(time.perf_counter() - t0)
            if c["episodes"] % cfg.train.checkpoint_every == 0:
                c["wall_time"] = row["wall_time"]
                s.save_last()
        bar.batch(data.numel(), sps, exploration.eps, bool(data["next", "done"].any()))
        if budget_reached(cfg.train, c):
            break
        s.collector.update_policy_weights_()

    bar.close()
    s.collector.shutdown()  # closes the training env (and its workers) too
    final = final_eval(cfg, evaluator, c, s.source)
    if learner.average is not None:  # the same run's two final networks, side by side
        final["online"] = summarize(envs.episodes(s.greedy, cfg.train.final_eval_episodes, final=True))
    s.save_last()
    s.episode_log.close()
    run.finish(s.meta, final, c)
    close_logger(s.logger)
    envs.close()
    print(finish_line(run, c, final))
    return final


# -- K members in one process -------------------------------------------------------------------------------------
@dataclass
class Member:
    """One seed of a K-member job: an ordinary run, with its own directory, counters, exploration and logs."""
    k: int
    seed: int
    cfg: DictConfig
    run: RunDir
    ckpt: dict | None
    c: dict = field(default_factory=new_counters)
    finished: bool = False
    source: str | None = None
    meta: dict = field(default_factory=dict)
    log: Any = None  # runs.EpisodeLog
    logger: Any = None
    evaluator: Evaluator | None = None
    tracker: EpisodeTracker | None = None
    final: dict | None = None


def job_seeds(cfg: DictConfig) -> list[int]:
    """The seeds a job trains as members: `train.seeds`, or `seed` alone."""
    return list(cfg.train.seeds or [cfg.seed])


def member_config(cfg: DictConfig, seed: int) -> DictConfig:
    """The config a single run with `seed` would have (train.seeds kept: it says how the run was made)."""
    mcfg = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    mcfg.seed = seed
    return mcfg


def member_runs(cfg: DictConfig, job_dir: Path, in_sweep: bool, device: torch.device) -> list[Member]:
    """The members still to train (finished ones are skipped), each with its plan."""
    members = []
    for seed in job_seeds(cfg):
        mcfg = member_config(cfg, seed)
        run = RunDir(job_dir if not cfg.train.seeds else job_dir.parent / run_name(cfg, seed))  # one seed: its own
        todo = plan(run, OmegaConf.to_container(mcfg, resolve=True), cfg.train.resume, in_sweep, map_location=device)
        if todo.action != "skip":
            members.append(Member(len(members), seed, mcfg, run, todo.ckpt))
    ckpts = common_resume_point([m.run for m in members], [m.ckpt for m in members], device)
    for m, ckpt in zip(members, ckpts):
        m.ckpt = ckpt
    return members


class MemberJob:
    """What the K members of a job share: one batched env of K x B scenes (member k's are those of a single run
    with its seed), one stacked learner and replay, the evaluation envs and net; each member's exploration and random
    generators. Built in a fixed order, resumed members restored, every member's run directory started."""

    def __init__(self, cfg: DictConfig, members: list[Member], device: torch.device) -> None:
        K, B = len(members), scenes(cfg.env)
        self.cfg, self.members = cfg, members
        env = build_env(cfg, 0, K * B, "batched")
        env.base_env.retry_failed = cfg.train.retry_failed  # the training scenes only: evaluation envs never replay
        self.specs = specs = env_specs(env, cfg.env.action)
        self.gens = [member_generators(m.seed, device) for m in members]
        experts, init = member_experts(cfg, members, env, device)
        self.learner = build_stacked_learner(cfg, env, [m.seed for m in members], device, cfg.algo.compile, init)
        a = cfg.algo
        self.replay = StackedReplay(K, a.buffer_size, a.batch_size, [g[1] for g in self.gens], device, a.n_steps,
                                    a.gamma, a.replay == "prioritized", a.priority_alpha, a.priority_beta,
                                    a.priority_beta_updates)
        action_spec = env.action_spec_unbatched.to(device)
        self.explore = [build_exploration(m.cfg, action_spec, expert, device, g[0]) for m, (expert, _), g in
                        zip(members, experts, self.gens)]
        self.eval_qnet = member_qnet(cfg, specs["observation_shape"], specs["n_actions"], 0, device)
        self.greedy = greedy = make_greedy_policy(self.eval_qnet, action_spec)
        self.envs = EvalEnvs("batched", cfg.train.eval_backend, partial(env_maker, cfg, EVAL_SEED),
                             final_workers=cfg.train.final_eval_workers)
        for m, (_, record) in zip(members, experts):
            if m.ckpt is not None:
                self.restore(m)
            start_member(cfg, m, record)
            m.evaluator = Evaluator(greedy, m.logger, m.run, partial(member_payload, m, self.learner, specs, record),
                                    self.envs, build_video(m.cfg, EVAL_SEED))
        self.env, self.B = env, B
        # checkpoints from before scene states were saved go on with fresh scenes (reproducible from the resume point)
        env.base_env.set_seeds([resumed_stream_seed(m.seed, m.c["episodes"]) if m.ckpt and "scenes" not in m.ckpt
                                else m.seed for m in members])
        self.policy = StackedPolicy(self.learner, self.explore)
        self.collector = build_collector(cfg, env, self.policy, K * B, 0, device)
        for m in members:  # after the collector, whose construction runs the policy once
            if m.ckpt is not None:
                self.gens[m.k][0].set_state(m.ckpt["explore_rng"])
                if "scenes" in m.ckpt:
                    self.restore_scenes(m)

    def restore(self, m: Member) -> None:
        self.learner.load_member_state_dict(m.k, m.ckpt["learner"])
        self.replay.load_member_state_dict(m.k, m.ckpt["replay"])
        self.explore[m.k].load_state_dict(m.ckpt["exploration"])

    def scenes(self, m: Member) -> torch.Tensor:
        """Member m's scenes in the job's simulator."""
        return torch.arange(m.k * self.B, (m.k + 1) * self.B)

    def scene_payload(self, m: Member) -> dict[str, Any]:
        """Member m's episodes in flight: its scenes in the simulator, the collector's view of them (observation,
        step count, return so far) and their rows' accumulators, so that a resumed run steps on exactly."""
        sl, carrier = self.scenes(m), self.collector._carrier
        return {"scenes": self.env.base_env.scene_state(sl),
                "carrier": {key: carrier.get(key)[sl].clone() for key in  # not the last step's policy outputs
                            carrier.exclude("collector", *self.policy.out_keys).keys(True, leaves_only=True)},
                "tracker": m.tracker.state_dict(carrier.get(("collector", "traj_ids"))[sl].tolist())}

    def restore_scenes(self, m: Member) -> None:
        sl, carrier = self.scenes(m), self.collector._carrier
        self.env.base_env.load_scene_state(sl, m.ckpt["scenes"])
        # TorchRL's collector starts its rollout state from a reset (its load_state_dict does not restore runtime
        # state), so the in-flight episodes' entries are put back into it here
        for key, value in m.ckpt["carrier"].items():
            carrier.get(key)[sl] = value.to(carrier.get(key).device)
        m.tracker.load_state_dict(m.ckpt["tracker"], carrier.get(("collector", "traj_ids"))[sl].tolist())

    def update(self, n: int) -> tuple[list[list[float]], list[list[float]]]:
        """n stacked updates on replay samples: each member's TD losses and max-Q, [K][n]."""
        compiled = self.learner.compile_seconds
        losses, max_qs = self.learner.learn(self.replay, n)
        if compiled is None and self.learner.compile_seconds is not None:  # compiled just now, a resumed run too
            print(f"compiled the stacked update of {self.learner.members} member"
                  f"{'s' if self.learner.members > 1 else ''} in "
                  f"{self.learner.compile_seconds:.1f} s")
        return torch.stack(losses).T.tolist(), torch.stack(max_qs).T.tolist()

    def evaluate(self, m: Member, n: int, final: bool = False) -> dict[str, Any]:
        self.eval_qnet.load_state_dict(member_state(self.learner.eval_params, m.k))
        return m.evaluator(n, m.c, final)

    def evaluate_online(self, m: Member, n: int) -> dict[str, Any]:
        """Member m's online network on the final evaluation's scenes (where the evaluated one is an average)."""
        self.eval_qnet.load_state_dict(member_state(self.learner.params, m.k))
        return summarize(self.envs.episodes(self.greedy, n, final=True))

    def last_payload(self, m: Member) -> dict[str, Any]:
        return {**member_payload(m, self.learner, self.specs, m.meta["transfer"]["expert"]),
                "learner": self.learner.member_state_dict(m.k), "replay": self.replay.member_state_dict(m.k),
                "exploration": self.explore[m.k].state_dict(), "explore_rng": self.gens[m.k][0].get_state(),
                "counters": dict(m.c), "logger": logger_state(self.cfg, m.logger), "started_at": m.meta["started_at"],
                **self.scene_payload(m)}

    def save_last(self, m: Member) -> None:
        checkpoint.save(m.run.last, self.last_payload(m))

    def save_group(self, members: list[Member]) -> None:
        """The members' last.pt as one checkpoint, so that a stop while writing them still resumes them together."""
        write_group([m.run for m in members], (self.last_payload(m) for m in members))  # one payload at a time

    def finish(self, m: Member) -> str:
        """Member m's final evaluation, checkpoint and run.json; returns its finish line."""
        m.final = final_eval(m.cfg, lambda n, _c, final: self.evaluate(m, n, final), m.c, m.source)
        if self.learner.average is not None:  # the same run's two final networks, side by side
            m.final["online"] = self.evaluate_online(m, m.cfg.train.final_eval_episodes)
        self.save_last(m)
        m.log.close()
        m.run.finish(m.meta, m.final, m.c)
        close_logger(m.logger)
        m.finished = True
        return finish_line(m.run, m.c, m.final)


def train_members(cfg: DictConfig, job_dir: Path, in_sweep: bool = False) -> dict[int, Any]:
    """Train the seeds `train.seeds` as K members of one process: K x env.batch_size scenes in one batched
    simulator (member k's scenes are those of a single run with its seed), one stacked learner. Each member writes
    the run directory a single run with its seed writes, beside `job_dir`."""
    device = resolve_device(cfg.device)
    members = member_runs(cfg, job_dir, in_sweep, device)
    if not members:
        return {}
    seed_everything(job_seeds(cfg)[0], device)  # members draw from their own generators; this fixes the rest
    K, B = len(members), scenes(cfg.env)
    job = MemberJob(cfg, members, device)
    bar = progress_bar(cfg, members[0].c)
    evals = EvalLines(bar.write, K)
    speed = Speed()  # one for the job: its members step, update and wait for evaluations together
    for data in job.collector:
        data = data.reshape(K, B)
        live = [m for m in members if not m.finished]
        for m in live:
            m.c["frames"] += B
            job.explore[m.k].step(B)
        speed.collected(live[0].c["frames"])  # the members' counters move together (one resume point)
        job.learner.store(job.replay, member_batch(data, cfg.algo.bootstrap_timeouts))

        if live[0].c["frames"] >= cfg.algo.warmup_steps:
            t0 = time.perf_counter()
            losses, max_qs = job.update(cfg.algo.updates_per_step * B)
            seconds = time.perf_counter() - t0
            for m in live:
                m.c["updates"] += len(losses[m.k])
                m.tracker.add_updates(losses[m.k], max_qs[m.k])
            speed.updated(seconds, len(losses[live[0].k]))

        block = min(m.c["episodes"] for m in live) // cfg.train.checkpoint_every
        for m in live:
            for row in m.tracker.finished(data[m.k], m.c, job.explore[m.k]):
                m.log.write(row)
                log_episode(m.logger, row, m.c["frames"])
                speed.log(m.logger, m.c["frames"])
                if m.k == live[0].k:
                    bar.episode(row)
                if cfg.train.eval_every and m.c["episodes"] % cfg.train.eval_every == 0:
                    t0 = time.perf_counter()
                    evals.add(m.seed, m.c["episodes"], job.evaluate(m, cfg.train.eval_episodes))
                    speed.left_out(time.perf_counter() - t0)
            if budget_reached(m.cfg.train, m.c):
                t0 = time.perf_counter()
                bar.write(job.finish(m))  # its final evaluation: the members still training wait for it
                speed.left_out(time.perf_counter() - t0)
        going = [m for m in members if not m.finished]
        if going and min(m.c["episodes"] for m in going) // cfg.train.checkpoint_every > block:
            for m in going:  # all at once, when the slowest passes a multiple: they resume from one point
                m.c["wall_time"] = m.tracker.wall_time()
            job.save_group(going)
        bar.batch(B, speed.env_steps_per_s(live[0].c["frames"]) * K, job.explore[live[0].k].eps,
                  bool(data["next", "done"].any()))
        if all(m.finished for m in members):
            break

    evals.flush()
    bar.close()
    job.collector.shutdown()
    job.envs.close()
    return {m.seed: m.final for m in members}


def member_experts(cfg: DictConfig, members: list[Member], env, device: torch.device):
    """Each member's expert, paired by seed, and (transfer.init=expert) the weights its network starts from."""
    experts = [build_expert(m.cfg, env, device, seed=m.seed) for m in members]
    if cfg.transfer.init != "expert":
        return experts, None
    for expert, record in experts:
        check_init(cfg, expert, record)
    return experts, [expert[0].state_dict() for expert, _ in experts]


def start_member(cfg: DictConfig, m: Member, record: dict | None) -> None:
    """A member's counters, run directory, episode log, logger and timers, as a single run starts them."""
    m.source = cfg.transfer.source or (record or {}).get("task")
    m.meta = run_meta(m.cfg, m.source, record, m.ckpt)
    if m.ckpt is not None:
        m.c.update(m.ckpt["counters"])
    m.logger = build_logger(m.cfg, m.run.path, m.run.name, m.source, (m.ckpt or {}).get("logger"), several=True,
                            resume_frames=m.c["frames"] if m.ckpt is not None else None)  # first, as build_single's
    m.log = m.run.start(m.cfg, m.meta, m.c["episodes"] if m.ckpt is not None else None)
    m.tracker = EpisodeTracker(m.c["wall_time"])


def member_generators(seed: int, device: torch.device) -> tuple[torch.Generator, torch.Generator]:
    """Member `seed`'s exploration (on the policy's device) and replay-sampling (CPU) generators."""
    explore_seed, replay_seed = np.random.SeedSequence([seed, 0x7E57]).generate_state(2)
    return (torch.Generator(device).manual_seed(int(explore_seed)), torch.Generator().manual_seed(int(replay_seed)))


def member_payload(m: Member, learner, specs: dict, expert_record: dict | None) -> dict[str, Any]:
    """What a member's checkpoints share with a single run's: config, specs, its Q-net, its expert."""
    return {"config": m.meta["config"], "specs": specs, "qnet": member_state(learner.eval_params, m.k),
            "expert": expert_record}


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
def main(cfg: DictConfig) -> None:
    if "RL_LOGGING_LEVEL" not in os.environ:  # the command's, not an import's: TorchRL's INFO lines (a buffer's
        logging.getLogger("torchrl").setLevel(logging.WARNING)  # storage, built) are not the run's news
    hydra_cfg = HydraConfig.get()
    in_sweep = hydra_cfg.mode == RunMode.MULTIRUN
    if in_sweep:
        # A launcher kills its workers on Ctrl-C: tqdm's default lock is a multiprocessing semaphore, which a killed
        # job leaves behind (the resource tracker's "leaked semaphore" warning). A job's bars are its own process's.
        tqdm.set_lock(threading.RLock())
    try:
        train(cfg, Path(hydra_cfg.runtime.output_dir), in_sweep=in_sweep)
    except (ConfigError, ExpertError, checkpoint.CheckpointError) as err:
        remove_refused(Path(hydra_cfg.runtime.output_dir))
        if in_sweep:
            # Hydra records the failure against this job and, once the other jobs are done, reports the first
            # failed job's (an exit here would take the launcher's worker, and its siblings' runs, down with it);
            # a compact exception it reports as its one line, not a traceback. Each failed job says so as it
            # fails, so that none goes unreported.
            print(f"job {' '.join(hydra_cfg.overrides.task)} failed: {err}", file=sys.stderr, flush=True)
            raise CompactHydraException(f"error: {err}") from err
        fail(str(err))  # these name their own fix
    except KeyboardInterrupt:
        if in_sweep:
            raise  # to the sweep's own process, below
        # checkpoints/last.pt is the exact resume point; what ran after it is run again identically
        train_interrupted(["train.resume=true"], "continues from the last checkpoint (every "
                          "train.checkpoint_every episodes; before the first, from the start)")


def train_interrupted(extra: list[str], what_it_does: str) -> NoReturn:
    """Ctrl-C: the command that goes on is the one given, options included, plus `extra`."""
    given = [a for a in sys.argv[1:] if not a.startswith("train.resume=")]
    interrupted("trl_torchrl.train", [*given, *extra], what_it_does)


if __name__ == "__main__":
    if error := requested_extra_error(sys.argv[1:], CONFIG_PATH) or override_error(sys.argv[1:], CONFIG_PATH):
        fail(error)
    try:
        main()
    except KeyboardInterrupt:  # a -m sweep's own process: Hydra's launcher lets it through
        train_interrupted([], "again continues the sweep: its finished runs are skipped, its stopped ones resume "
                          "from their last checkpoint")
