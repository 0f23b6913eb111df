"""Builders: each turns one part of the config into a component of the training loop (env, expert, policy, loss,
buffer, logger, collector), as in TorchRL's reference recipes. `train.py` composes them."""

from __future__ import annotations

import os
from functools import partial
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict.nn import TensorDictSequential
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn
from torchrl.collectors import Collector, MultiAsyncCollector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate
from torchrl.record.loggers import Logger, get_logger
from torchrl.record.loggers.tensorboard import TensorboardLogger

from trl_torchrl.config import ConfigError, env_overrides_from
from trl_torchrl.envs import make_env, worker_env_fns
from trl_torchrl.learn.video import EvalVideo, video_env
from trl_torchrl.modules import (ATTENTION_ENCODERS, ATTENTION_KEYS, TransferExploration, make_greedy_policy, make_qnet,
                                 net_config)
from trl_torchrl import zoo
from trl_torchrl.runs import ExpertError, find_expert, recipe_of, remove_refused
from trl_torchrl.transfer import load_expert


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device=cuda but no CUDA device is visible: use device=auto or device=cpu")
    return torch.device(name)


def env_maker(cfg: DictConfig, seed: int, num_workers: int, backend: str = "highway"):
    """`build_env`'s env as a picklable function of no arguments (what a spawned worker builds its env with)."""
    overrides = env_overrides_from(OmegaConf.to_container(cfg.env, resolve=True))
    if backend == "batched":  # num_workers scenes in one torch simulator (env.batch_size)
        return partial(make_env, cfg.task.name, seed=seed, backend="batched", batch_size=num_workers,
                       action=cfg.env.action, kernel=cfg.env.kernel, **overrides)
    return partial(make_env, cfg.task.name, seed=seed, num_workers=num_workers, action=cfg.env.action, **overrides)


def build_env(cfg: DictConfig, seed: int, num_workers: int, backend: str = "highway"):
    return env_maker(cfg, seed, num_workers, backend)()


def build_expert(cfg: DictConfig, env, device: torch.device, seed: int | None = None):
    """The expert's frozen greedy policy and record, paired by `seed` (default: cfg.seed); (None, None) without
    transfer."""
    t = cfg.transfer
    if t.source is None and t.checkpoint is None:
        return None, None
    if t.checkpoint:
        policy, record = load_expert(Path(t.checkpoint), env, cfg.env.action, device)
        if t.source is not None and record["task"] != t.source:  # the run would be labelled with the wrong source
            raise ExpertError(f"transfer.checkpoint {t.checkpoint} is an expert of task {record['task']!r}, not "
                              f"transfer.source={t.source}: drop transfer.source (the checkpoint names its task) or "
                              f"set transfer.source={record['task']}")
        if t.experts_dir:  # an experiment's lookup default, or a user's: either way it is not used
            announce(f"the expert is transfer.checkpoint={t.checkpoint}; transfer.experts_dir="
                     f"{t.experts_dir}, where transfer.source is looked up, is not used")
        return policy, record
    if t.experts_dir and not Path(t.experts_dir).is_dir():  # a mistyped path, not an expert to train
        raise ExpertError(f"transfer.experts_dir={t.experts_dir} is not a directory: check the path, or leave it "
                          "unset to look under runs_dir")
    try:
        path = find_expert(t.experts_dir or cfg.runs_dir, t.source, cfg.algo.name, cfg.seed if seed is None else seed,
                           cfg.env.version, like=OmegaConf.to_container(cfg, resolve=True))
    except ExpertError:
        path = zoo_expert(cfg) if t.zoo and not t.experts_dir else None  # a named experts dir never falls back
        if path is None:
            raise
    else:
        announce(f"the expert of task {t.source!r} is {path}")
    return load_expert(path, env, cfg.env.action, device)


_announced: set[str] = set()


def announce(line: str) -> None:
    """Say which expert a run found, once per process (K members may share one)."""
    if line not in _announced:
        _announced.add(line)
        print(line)


def zoo_expert(cfg: DictConfig) -> Path | None:
    """The shipped agent of transfer.source with the student's algo and recipe, said in one line (once per process);
    None where the zoo has none (its agents are intersection-v0's: none for another version)."""
    if cfg.env.version != "v0":
        return None
    found = zoo.lookup(cfg.transfer.source, cfg.algo.name, recipe_of(OmegaConf.to_container(cfg, resolve=True)))
    if found is None:
        return None
    path, entry = found
    announce(f"no finished {cfg.algo.name} run of task {cfg.transfer.source!r} under {cfg.runs_dir}/: the "
             f"expert is the zoo's {zoo.describe(entry)}")
    return path


def check_init(cfg: DictConfig, expert, expert_record) -> None:
    """transfer.init=expert needs an expert with the student's network."""
    if expert is None:
        raise ConfigError("transfer.init=expert needs an expert: set transfer.source=<task> or transfer.checkpoint")
    student = net_config(cfg.algo)  # every argument of make_qnet: a new one is compared without a change here
    shape = [k for k in student if k not in ATTENTION_KEYS or cfg.algo.encoder in ATTENTION_ENCODERS]
    differ = [k for k in shape if expert_record[k] != student[k]]
    if differ:
        keys = {k: k if k == "algo" else f"algo.{k}" for k in differ}  # the algo's name is the `algo` group
        values = {k: str(expert_record[k]).replace(" ", "") for k in differ}
        raise ExpertError("transfer.init=expert needs the same network: "
                          + ", ".join(f"{keys[k]}: expert {expert_record[k]} vs student {student[k]}" for k in differ)
                          + f"; set {' '.join(f'{keys[k]}={values[k]}' for k in differ)} (the expert's), "
                          "or use transfer.init=scratch")


def build_policy(cfg: DictConfig, env, expert, expert_record, device: torch.device):
    obs_shape = env.observation_spec["observation"].shape[len(env.batch_size):]
    qnet = make_qnet(obs_shape=obs_shape, n_actions=int(env.action_spec.space.n), **net_config(cfg.algo)).to(device)
    if cfg.transfer.init == "expert":
        check_init(cfg, expert, expert_record)
        qnet.load_state_dict(expert[0].state_dict())
    action_spec = env.action_spec_unbatched.to(device)  # per scene: the policy sees batches of any size
    greedy = make_greedy_policy(qnet, action_spec)
    exploration = build_exploration(cfg, action_spec, expert, device)
    return qnet, greedy, exploration, TensorDictSequential(greedy, exploration)


def build_average(cfg: DictConfig, qnet: torch.nn.Module) -> AveragedModel | None:
    """algo.average's exponential moving average of the Q-net's weights, from its initial weights (None: none)."""
    if cfg.algo.average is None:
        return None
    average = AveragedModel(qnet, next(qnet.parameters()).device, multi_avg_fn=get_ema_multi_avg_fn(cfg.algo.average))
    average.update_parameters(qnet)  # the first update copies: the average starts at the initial weights
    return average


def build_loss(cfg: DictConfig, greedy, env):
    loss = DQNLoss(greedy, loss_function=cfg.algo.loss, delay_value=True, double_dqn=cfg.algo.double_dqn,
                   action_space=env.action_spec_unbatched)
    loss.make_value_estimator(gamma=cfg.algo.gamma)
    if cfg.algo.target_update == "hard":
        updater = HardUpdate(loss, value_network_update_interval=cfg.algo.target_period)
    else:
        updater = SoftUpdate(loss, tau=cfg.algo.tau)
    return loss, updater


def build_buffer(cfg: DictConfig, device: torch.device) -> ReplayBuffer:
    return ReplayBuffer(storage=LazyTensorStorage(cfg.algo.buffer_size, device=device), batch_size=cfg.algo.batch_size)


def build_logger(cfg: DictConfig, run_dir: Path, run_name: str, source: str | None, state: dict | None,
                 several: bool = False, resume_frames: int | None = None) -> Logger:
    """The run's logger; `several`: one of the K members of a process (W&B then opens one run per member);
    `resume_frames`: the step a resumed run goes on from. What a stopped run logged after its checkpoint is run
    again, step for step: the CSV logger's rows past that step are dropped and TensorBoard purges its events there,
    so the curves hold each step once. (W&B cannot rewind an offline run: its steps past the checkpoint are logged
    twice, with the same values.)"""
    backend = cfg.logger.backend
    if resume_frames is not None and backend == "tensorboard":
        # into the directory it started in (its saved state names the writer's own, one level too deep); the steps
        # it logs are given, so there are no counters to restore
        return PurgingTensorboardLogger(exp_name=run_name, log_dir=str(run_dir / "logs"), purge_step=resume_frames + 1)
    kwargs: dict[str, Any] = {}
    refusals: tuple[type[Exception], ...] = ()  # the backend's errors that name a fix, not a fault
    if backend == "wandb":
        from wandb.errors import UsageError  # e.g. online with no credentials and no terminal to ask for them

        refusals = (UsageError,)
        mode = cfg.logger.mode
        if mode == "auto":
            mode = "online" if os.environ.get("WANDB_API_KEY") else "offline"
        tags = [f"task:{cfg.task.name}", f"algo:{cfg.algo.name}", f"seed:{cfg.seed}",
                f"source:{source or 'none'}", *cfg.logger.tags]
        setting = run_name.rsplit("_seed", 1)[0]  # the run without its seed: seeds of one setting group together
        if cfg.experiment.name:
            tags.append(f"experiment:{cfg.experiment.name}")
        kwargs["wandb_kwargs"] = {"project": cfg.logger.project, "group": cfg.logger.group or cfg.experiment.name
                                  or setting, "job_type": setting, "tags": tags, "mode": mode, "dir": str(run_dir),
                                  "config": OmegaConf.to_container(cfg, resolve=True)}
        if several:
            kwargs["wandb_kwargs"]["reinit"] = "create_new"
        if state is not None:
            kwargs["wandb_kwargs"].update(id=state.get("local", {}).get("id"), resume="allow")
            state = None
    try:
        logger = get_logger(backend, logger_name=str(run_dir / "logs"), experiment_name=run_name, state_dict=state,
                            **kwargs)
    except refusals as err:
        remove_refused(run_dir)  # a member's directory, made for the logger (train's handler removes a job's)
        if "api key" not in str(err).lower():
            raise ConfigError(f"W&B refused the run ({err}): fix the logger setting it names (logger.project, "
                              "logger.group, logger.tags)") from None
        raise ConfigError(f"W&B cannot start the run online ({err}): log in with `wandb login` or WANDB_API_KEY="
                          "<key>, or pass logger.mode=offline and `wandb sync` its wandb/ directory later") from None
    if resume_frames is not None and backend == "csv":  # before its first row: it appends to the files it finds
        rewind_csv_scalars(Path(logger.experiment.log_dir) / "scalars", resume_frames)
    if backend == "tensorboard":  # the run's config in its Text tab, as W&B shows it (a resumed run has it already)
        yaml = OmegaConf.to_yaml(cfg, resolve=True)
        logger.experiment.add_text("config", "".join(f"    {line}\n" for line in yaml.splitlines()))
    return logger


def rewind_csv_scalars(scalars: Path, step: int) -> None:
    """Keep, in each of the CSV logger's scalar files (`step,value` rows), the rows up to `step` (and not a last row
    a stop cut short)."""
    def before(row: str) -> bool:
        first, _, rest = row.partition(",")
        return row.endswith("\n") and first.isdigit() and bool(rest.strip()) and int(first) <= step

    for path in scalars.rglob("*.csv"):
        rows = path.read_text().splitlines(keepends=True)
        kept = [r for r in rows if before(r)]
        if len(kept) < len(rows):
            tmp = path.with_suffix(".csv.tmp")
            tmp.write_text("".join(kept))
            os.replace(tmp, path)


class PurgingTensorboardLogger(TensorboardLogger):
    """TorchRL's TensorBoard logger whose writer purges the events at and after `purge_step` (a resumed run's)."""

    def __init__(self, exp_name: str, log_dir: str, purge_step: int) -> None:
        self._purge_step = purge_step
        super().__init__(exp_name=exp_name, log_dir=log_dir)

    def _create_experiment(self):
        from torch.utils.tensorboard import SummaryWriter

        return SummaryWriter(log_dir=os.path.join(self.log_dir, self.exp_name), purge_step=self._purge_step)


def close_logger(logger: Logger) -> None:
    """Flush and close a finished run's logger: a W&B run is finished (its files, media included, written) and a
    TensorBoard writer closed; CSV writes as it goes."""
    experiment = getattr(logger, "experiment", None)
    if hasattr(experiment, "finish"):  # wandb.Run
        experiment.finish()
    elif hasattr(experiment, "close"):  # SummaryWriter
        experiment.close()


def build_video(cfg: DictConfig, seed: int) -> EvalVideo | None:
    """The evaluator's video: one greedy episode in highway-env, on the scene stream `seed`, in the run's env;
    None when train.video_every is 0."""
    if not cfg.train.video_every:
        return None
    overrides = env_overrides_from(OmegaConf.to_container(cfg.env, resolve=True))
    return EvalVideo(cfg.train.video_every, partial(video_env, cfg.task.name, seed, cfg.env.action, **overrides))


def build_exploration(cfg: DictConfig, action_spec, expert, device: torch.device,
                      generator: torch.Generator | None = None) -> TransferExploration:
    x = cfg.algo.exploration
    return TransferExploration(
        action_spec, expert, beta0=cfg.transfer.beta0 if expert is not None else 0.0,
        transfer_steps=cfg.transfer.steps, eps_init=x.eps_init, eps_end=x.eps_end, exploration_steps=x.steps,
        schedule=x.schedule, generator=generator,
    ).to(device)


def build_collector(cfg: DictConfig, env, policy, workers: int, seed: int, device: torch.device):
    if cfg.env.collector == "async":
        # each worker process steps its own scene and policy copy and hands over transitions one at a time, so no
        # worker waits for a slower one; the order of the transitions is not reproducible
        fns = worker_env_fns(cfg.task.name, seed=seed, num_workers=workers, action=cfg.env.action,
                             **env_overrides_from(OmegaConf.to_container(cfg.env, resolve=True)))
        return MultiAsyncCollector(fns, policy, frames_per_batch=1, total_frames=-1, policy_device=device,
                                   env_device="cpu", storing_device=device)
    # the Q-policy keeps no recurrent state, so it needs none of the transforms (InitTracker) TorchRL would add
    return Collector(env, policy, frames_per_batch=env.batch_size.numel() or 1, total_frames=-1,
                     policy_device=device, env_device="cpu", storing_device=device,
                     auto_register_policy_transforms=False, trust_policy=True)


def logger_state(cfg: DictConfig, logger: Logger) -> dict[str, Any]:
    """What a resumed run needs to continue its logs: the logger's state, or the W&B run id to reattach to. The CSV
    logger's state holds every row it has logged; its files hold them too and every scalar here is logged at its
    step, so only its counters go into the checkpoint, which would otherwise grow with the run."""
    if cfg.logger.backend == "wandb":
        return {"local": {"id": getattr(getattr(logger, "experiment", None), "id", None)}}
    state = logger.state_dict()
    if "scalars" in state.get("local", {}):
        state["local"] = {**state["local"], "scalars": {}}
    return state
