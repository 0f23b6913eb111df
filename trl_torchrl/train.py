"""Train DQN / dueling DQN on a driving task, optionally guided by an expert from another task.

    python -m trl_torchrl.train task=left algo=dueling
    python -m trl_torchrl.train task=left transfer.source=straight

Builders turn the config into components; `train` is the one explicit loop where they meet:
collector -> replay buffer -> DQN loss -> Adam -> target update -> exploration schedule -> metrics / checkpoints.
"""

from __future__ import annotations

import csv
import json
import os
import random
import sys
import time
import warnings
from collections import defaultdict, deque
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector, MultiAsyncCollector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate
from torchrl.record.loggers import Logger, get_logger
from tqdm import tqdm

from trl_torchrl import checkpoint
from trl_torchrl.config import ConfigError, env_overrides_from, register, validate
from trl_torchrl.envs import make_env, worker_env_fns
from trl_torchrl.evaluate import EVAL_SEED, run_episodes, summarize
from trl_torchrl.modules import RULES, TransferExploration, make_greedy_policy, make_qnet
from trl_torchrl.transfer import ExpertError, env_specs, find_expert, load_expert, read_run

EPISODE_FIELDS = ["episode", "frames", "return", "length", "distance", "speed", "crashed", "arrived", "success",
                  "epsilon", "p_expert", "frac_expert", "frac_random", "frac_student", "td_loss", "max_q",
                  "wall_time"]
MAX_Q_EVERY = 8  # updates between mean-max-Q samples (logged per episode, as train/max_q)
REPLAY_KEYS = ["observation", "action", ("next", "observation"), ("next", "reward"), ("next", "done"),
               ("next", "terminated")]


def default_run_name(name: str, task: str, algo: str, source: str | None, checkpoint_path: str | None, init: str,
                     seed: int) -> str:
    if name:
        return name
    if source is None and checkpoint_path is None:
        tag = "scratch"
    else:
        tag = f"tl-{source or 'checkpoint'}" + ("-init" if init == "expert" else "")
    return f"{task}_{algo}_{tag}_seed{seed}"


def scaled(n: int, scale: float) -> int:
    """An experiment's budget `n` times `experiment.scale`, at least 1."""
    return max(1, round(n * scale))


def experiment_dir(name: str, scale: float) -> str:
    """Where an experiment's sweep writes its runs: scaled-down sweeps get their own directory, so a quick look is
    never mistaken for (or skipped as) the full-budget run."""
    return name if scale == 1 else f"{name}_scale{scale:g}"


OmegaConf.register_new_resolver("trl_run_name", default_run_name, replace=True)
OmegaConf.register_new_resolver("trl_scaled", scaled, replace=True)
OmegaConf.register_new_resolver("trl_experiment_dir", experiment_dir, replace=True)
register()
# Installed packages carry the configs inside (pyproject maps conf/ to trl_torchrl/conf); a checkout has conf/.
_PACKAGED_CONF = Path(__file__).parent / "conf"
CONFIG_PATH = str(_PACKAGED_CONF if _PACKAGED_CONF.is_dir() else Path(__file__).parent.parent / "conf")
# conf/hydra/launcher/{ray,submitit_*}.yaml share their plugin's config name on purpose: Hydra validates them
# against the plugin's schema when it is installed, and they still compose when it is not (launchers.py then names
# the extra). Hydra 1.3 warns about that match as deprecated; it is the intended behaviour here.
warnings.filterwarnings("ignore", message=r"(?s).*is validated against ConfigStore schema with the same name")


# -- builders ----------------------------------------------------------------------------------------------------
def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device=cuda but no CUDA device is visible: use device=auto or device=cpu")
    return torch.device(name)


def build_env(cfg: DictConfig, seed: int, num_workers: int, backend: str = "highway"):
    overrides = env_overrides_from(OmegaConf.to_container(cfg.env, resolve=True))
    if backend == "batched":  # num_workers scenes in one torch simulator (env.batch_size)
        return make_env(cfg.task.name, seed=seed, backend="batched", batch_size=num_workers, action=cfg.env.action,
                        kernel=cfg.env.kernel, **overrides)
    return make_env(cfg.task.name, seed=seed, num_workers=num_workers, action=cfg.env.action, **overrides)


def resumed_stream_seed(seed: int, episodes: int) -> int:
    """The scene stream of a resumed parallel run: fresh scenes, reproducible from the seed and the resume point."""
    return int(np.random.SeedSequence([seed, episodes]).generate_state(1)[0])


def build_expert(cfg: DictConfig, env, device: torch.device):
    t = cfg.transfer
    if t.source is None and t.checkpoint is None:
        return None, None
    path = Path(t.checkpoint) if t.checkpoint else find_expert(t.experts_dir or cfg.runs_dir, t.source,
                                                               cfg.algo.name, cfg.seed)
    return load_expert(path, env, cfg.env.action, device)


def build_policy(cfg: DictConfig, env, expert, expert_record, device: torch.device):
    obs_shape = env.observation_spec["observation"].shape[len(env.batch_size):]
    qnet = make_qnet(cfg.algo.name, obs_shape, int(env.action_spec.space.n), cfg.algo.num_cells,
                     cfg.algo.encoder).to(device)
    if cfg.transfer.init == "expert":
        if expert is None:
            raise ConfigError("transfer.init=expert needs an expert: set transfer.source=<task> or transfer.checkpoint")
        net = (expert_record["algo"], expert_record["num_cells"], expert_record["encoder"])
        if net != (cfg.algo.name, list(cfg.algo.num_cells), cfg.algo.encoder):
            raise ExpertError(f"transfer.init=expert needs the same network: expert is {' '.join(map(str, net))}, "
                              f"student is {cfg.algo.name} {list(cfg.algo.num_cells)} {cfg.algo.encoder}; "
                              "use transfer.init=scratch or a matching algo")
        qnet.load_state_dict(expert[0].state_dict())
    action_spec = env.action_spec_unbatched.to(device)  # per scene: the policy sees batches of any size
    greedy = make_greedy_policy(qnet, action_spec)
    x = cfg.algo.exploration
    exploration = TransferExploration(
        action_spec, expert, beta0=cfg.transfer.beta0 if expert is not None else 0.0,
        transfer_steps=cfg.transfer.steps, eps_init=x.eps_init, eps_end=x.eps_end, exploration_steps=x.steps,
        schedule=x.schedule,
    ).to(device)
    return qnet, greedy, exploration, TensorDictSequential(greedy, exploration)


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


def build_logger(cfg: DictConfig, run_dir: Path, run_name: str, source: str | None, state: dict | None) -> Logger:
    backend = cfg.logger.backend
    kwargs: dict[str, Any] = {}
    if backend == "wandb":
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
        if state is not None:
            kwargs["wandb_kwargs"].update(id=state.get("local", {}).get("id"), resume="allow")
            state = None
    return get_logger(backend, logger_name=str(run_dir / "logs"), experiment_name=run_name, state_dict=state,
                      **kwargs)


# -- run directory ------------------------------------------------------------------------------------------------
class EpisodeLog:
    """episodes.csv: one row per finished training episode (kept in step with the checkpoint on resume)."""

    def __init__(self, path: Path, keep_until: int | None) -> None:
        self.path = path
        rows = []
        if keep_until is not None and path.exists():
            with path.open() as f:
                rows = [r for r in csv.DictReader(f) if int(r["episode"]) <= keep_until]
        self._f = path.open("w", newline="")
        self._w = csv.DictWriter(self._f, fieldnames=EPISODE_FIELDS)
        self._w.writeheader()
        self._w.writerows(rows)
        self._f.flush()

    def write(self, row: dict[str, Any]) -> None:
        self._w.writerow(row)
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def write_json(path: Path, payload: dict) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2, sort_keys=True))
    tmp.replace(path)


def rng_state() -> dict[str, Any]:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


def differing_settings(saved: dict[str, Any], now: dict[str, Any], budget: bool = True) -> list[str]:
    """The config groups in which `now` describes another run than the `saved` config of a run directory.

    A run is its task, algo, env, seed, transfer and (unless resuming) budget; where it looked up its expert and how
    often it logs or evaluates do not count. Keys the saved config lacks (fields added to the schema since, at their
    defaults) do not count either, so runs stay valid across versions."""
    keys = ["task", "algo", "env", "seed", "transfer"] + (["train"] if budget else [])
    ignore = {"transfer": {"experts_dir"}, "train": set(now.get("train", {})) - {"episodes", "frames"}}

    def same(old: Any, new: Any, skip: set = frozenset()) -> bool:
        if isinstance(old, dict) and isinstance(new, dict):
            return all(k in skip or k not in new or same(v, new[k]) for k, v in old.items())
        return old == new

    return [k for k in keys if k in saved and not same(saved[k], now.get(k), ignore.get(k, set()))]


# -- the loop -----------------------------------------------------------------------------------------------------
def train(cfg: DictConfig, run_dir: Path, in_sweep: bool = False) -> dict[str, Any]:
    """Train one run into `run_dir`. In a sweep (`in_sweep`), a run stopped part-way resumes by itself, so that
    running a stopped sweep again continues it."""
    validate(cfg)
    device = resolve_device(cfg.device)
    run_name = run_dir.name
    last_path, best_path = run_dir / "checkpoints" / "last.pt", run_dir / "checkpoints" / "best.pt"
    if cfg.train.resume and not last_path.is_file():
        raise ConfigError(f"train.resume=true but {last_path} does not exist: drop train.resume to start this run")
    now = OmegaConf.to_container(cfg, resolve=True)
    meta_before = read_run(run_dir)
    if meta_before and meta_before.get("status") == "finished" and not cfg.train.resume:
        # A rerun of a finished run (e.g. of a sweep that stopped part-way) has nothing to do, if it is the same run.
        differ = differing_settings(meta_before["config"], now)
        if differ:
            raise ConfigError(f"{run_dir} holds a finished run with other {', '.join(differ)} settings: use "
                              "run_name=<new name> or another runs_dir for this one")
        print(f"{run_dir} already finished (see its eval.json): skipping; use run_name=<new name> for another run")
        return json.loads((run_dir / "eval.json").read_text())
    resume = cfg.train.resume or (in_sweep and last_path.is_file())
    if not resume and (last_path.exists() or (run_dir / "episodes.csv").exists()):
        if not in_sweep:
            raise ConfigError(f"run directory {run_dir} already holds a run: pass train.resume=true to continue it, "
                              "or run_name=<new name> to start another")
        print(f"{run_dir} stopped before its first checkpoint: starting it again")
    ckpt = checkpoint.load(last_path, map_location=device) if resume else None
    if ckpt is not None and not cfg.train.resume:
        print(f"{run_dir} stopped at episode {ckpt['counters']['episodes']}: resuming it")
    if ckpt is not None:
        differ = differing_settings(ckpt["config"], now, budget=False)
        if differ:
            raise ConfigError(f"cannot resume {run_dir}: its {', '.join(differ)} settings differ from the ones given "
                              "now; resume with the original settings or start a new run_name")

    if device.type == "cpu":
        # The Q-net is tiny: extra intra-op threads only spin and take the core from the simulator (and from a
        # second run beside this one).
        torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    random.seed(cfg.seed)
    # scenes stepped per collector batch: highway-env processes, or the batched backend's batch; evaluation (and the
    # expert's spec check) always runs in highway-env, the reference
    backend = cfg.env.get("backend", "highway")
    workers = cfg.env.batch_size if backend == "batched" else cfg.env.num_workers
    asynchronous = cfg.env.collector == "async"
    eval_env = build_env(cfg, EVAL_SEED, 1)
    env = eval_env if asynchronous else build_env(cfg, cfg.seed, workers, backend)  # async: specs only; see below
    expert, expert_record = build_expert(cfg, eval_env, device)
    qnet, greedy, exploration, policy = build_policy(cfg, env, expert, expert_record, device)
    loss, updater = build_loss(cfg, greedy, env)
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.algo.lr)
    buffer = build_buffer(cfg, device)
    specs = env_specs(eval_env, cfg.env.action)
    c = {"frames": 0, "episodes": 0, "updates": 0, "best_success": -1.0, "best_return": -float("inf"),
         "wall_time": 0.0}
    if ckpt is not None:
        loss.load_state_dict(ckpt["loss"])
        optim.load_state_dict(ckpt["optimizer"])
        buffer.load_state_dict(ckpt["buffer"])
        exploration.load_state_dict(ckpt["exploration"])
        if isinstance(updater, HardUpdate):
            updater.counter = ckpt["updater_counter"]
        c.update(ckpt["counters"])
        if workers == 1:  # exact: the next training episode replays the scene it would have had
            env.base_env.episodes_started = c["episodes"]
        elif not asynchronous:  # approximate: fresh scene streams, episodes in flight at the checkpoint are dropped
            env.set_seed(resumed_stream_seed(cfg.seed, c["episodes"]))

    config_dict = OmegaConf.to_container(cfg, resolve=True)
    source = cfg.transfer.source or (expert_record or {}).get("task")  # an explicit checkpoint names its own task
    run_dir.mkdir(parents=True, exist_ok=True)
    meta = {"status": "running", "task": cfg.task.name, "algo": cfg.algo.name, "seed": cfg.seed,
            "transfer": {"source": source, "init": cfg.transfer.init, "expert": expert_record},
            "started_at": (ckpt or {}).get("started_at", datetime.now(timezone.utc).isoformat()), "config": config_dict}
    write_json(run_dir / "run.json", meta)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    logger = build_logger(cfg, run_dir, run_name, source, (ckpt or {}).get("logger"))
    episode_log = EpisodeLog(run_dir / "episodes.csv", c["episodes"] if ckpt is not None else None)

    if asynchronous:
        # each worker process steps its own scene and policy copy and hands over transitions one at a time, so no
        # worker waits for a slower one (2 workers: 1.90x one process here, lock step 1.43x); the order of the
        # transitions is not reproducible
        seed = cfg.seed if ckpt is None else resumed_stream_seed(cfg.seed, c["episodes"])
        fns = worker_env_fns(cfg.task.name, seed=seed, num_workers=workers, action=cfg.env.action,
                             **env_overrides_from(OmegaConf.to_container(cfg.env, resolve=True)))
        collector = MultiAsyncCollector(fns, policy, frames_per_batch=1, total_frames=-1, policy_device=device,
                                        env_device="cpu", storing_device=device)
    else:
        # the Q-policy keeps no recurrent state, so it needs none of the transforms (InitTracker) TorchRL would add
        collector = Collector(env, policy, frames_per_batch=workers, total_frames=-1, policy_device=device,
                              env_device="cpu", storing_device=device, auto_register_policy_transforms=False)
    if ckpt is not None:
        set_rng_state(ckpt["rng"])  # after the collector's construction, which may draw from the RNG

    def save_last() -> None:
        checkpoint.save(last_path, {
            "config": config_dict, "specs": specs, "qnet": qnet.state_dict(), "loss": loss.state_dict(),
            "optimizer": optim.state_dict(), "buffer": buffer.state_dict(), "exploration": exploration.state_dict(),
            "updater_counter": getattr(updater, "counter", 0), "counters": dict(c), "rng": rng_state(),
            "logger": logger.state_dict() if cfg.logger.backend != "wandb" else {"local": {"id": _wandb_id(logger)}},
            "expert": expert_record, "started_at": meta["started_at"]})

    batched_eval_envs: dict[int, Any] = {}

    def evaluate(n: int) -> dict[str, Any]:
        if cfg.train.eval_backend == "batched":  # n scenes of the evaluation stream, stepped together
            if n not in batched_eval_envs:
                batched_eval_envs[n] = build_env(cfg, EVAL_SEED, n, "batched")
            metrics = summarize(run_episodes(batched_eval_envs[n], greedy, n))
        else:
            metrics = summarize(run_episodes(eval_env, greedy, n))
        for k, v in metrics.items():
            logger.log_scalar(f"eval/{k}", v, step=c["frames"])
        better = (metrics["success_rate"], metrics["return"]) >= (c["best_success"], c["best_return"])
        if better:
            c["best_success"], c["best_return"] = metrics["success_rate"], metrics["return"]
            checkpoint.save(best_path, {"config": config_dict, "specs": specs, "qnet": qnet.state_dict(),
                                        "eval": metrics, "counters": dict(c), "expert": expert_record})
        return metrics

    by_frames = cfg.train.frames > 0
    budget = cfg.train.frames if by_frames else cfg.train.episodes
    done_so_far = c["frames"] if by_frames else c["episodes"]
    bar = tqdm(total=budget, initial=done_so_far, unit="step" if by_frames else "ep", disable=not cfg.train.progress,
               dynamic_ncols=True, file=sys.stderr)
    acc: dict[int, dict] = defaultdict(lambda: {"speed": 0.0, "rules": np.zeros(3)})  # by trajectory id
    update_stats = {"loss": [], "max_q": []}
    recent = deque(maxlen=50)
    t_start, frames_start, updates_start, wall_start = time.perf_counter(), c["frames"], c["updates"], c["wall_time"]
    t_updates = 0.0

    for data in collector:
        data = data.reshape(-1)
        c["frames"] += data.numel()
        exploration.step(data.numel())
        if not cfg.algo.bootstrap_timeouts:  # the loss bootstraps unless terminated: make time-outs terminal too
            data.set(("next", "terminated"), data.get(("next", "done")).clone())
        buffer.extend(data.select(*REPLAY_KEYS))

        if c["frames"] >= cfg.algo.warmup_steps:
            t0 = time.perf_counter()
            for _ in range(cfg.algo.updates_per_step * data.numel()):
                sample = buffer.sample()
                loss_td = loss(sample)
                optim.zero_grad()
                loss_td["loss"].backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), cfg.algo.grad_clip)
                optim.step()
                updater.step()
                c["updates"] += 1
                update_stats["loss"].append(loss_td["loss"].item())
                if c["updates"] % MAX_Q_EVERY == 0:  # a second forward pass: a sample of the updates is enough
                    with torch.no_grad():
                        update_stats["max_q"].append(qnet(sample.select("observation"))["action_value"].max(-1)[0]
                                                     .mean().item())
            t_updates += time.perf_counter() - t0

        nxt = data["next"]
        done = nxt["done"].view(-1)
        if done.any():  # the updates since the last finished episode, shared by the episodes ending in this batch
            update_means = {k: float(np.mean(v)) if v else float("nan") for k, v in update_stats.items()}
            update_stats = {"loss": [], "max_q": []}
        traj_ids = data["collector", "traj_ids"].view(-1).tolist()
        for w, traj in enumerate(traj_ids):
            acc[traj]["speed"] += float(nxt["speed"][w])
            acc[traj]["rules"][int(data["transfer_rule"][w])] += 1
            if not done[w]:
                continue
            c["episodes"] += 1
            length = int(nxt["step_count"][w])
            episode = acc.pop(traj)
            rules = episode["rules"] / max(episode["rules"].sum(), 1)
            row = {"episode": c["episodes"], "frames": c["frames"], "return": float(nxt["episode_reward"][w]),
                   "length": length, "distance": float(nxt["distance"][w]), "speed": episode["speed"] / length,
                   "crashed": int(nxt["crashed"][w]), "arrived": int(nxt["arrived"][w]),
                   "success": int(nxt["success"][w]), "epsilon": exploration.eps, "p_expert": exploration.p_expert,
                   **{f"frac_{RULES[k]}": float(rules[k]) for k in RULES},
                   "td_loss": update_means["loss"], "max_q": update_means["max_q"],
                   "wall_time": wall_start + time.perf_counter() - t_start}
            episode_log.write(row)
            for k, v in row.items():
                if k not in ("frames",):
                    logger.log_scalar(f"train/{k}", v, step=c["frames"])
            elapsed = time.perf_counter() - t_start
            sps = (c["frames"] - frames_start) / max(elapsed, 1e-9)
            logger.log_scalar("time/env_steps_per_s", sps, step=c["frames"])
            if t_updates > 0:
                logger.log_scalar("time/updates_per_s", (c["updates"] - updates_start) / t_updates, step=c["frames"])
            recent.append((row["return"], row["success"]))
            if not by_frames:
                bar.update(1)
            if cfg.train.eval_every and c["episodes"] % cfg.train.eval_every == 0:
                m = evaluate(cfg.train.eval_episodes)
                bar.write(f"episode {c['episodes']}: eval success {m['success_rate']:.2f} "
                          f"collision {m['collision_rate']:.2f} return {m['return']:.2f}")
            if c["episodes"] % cfg.train.checkpoint_every == 0:
                c["wall_time"] = row["wall_time"]
                save_last()
        if recent and done.any():  # once per batch: a batched env finishes several episodes per step
            bar.set_postfix(sps=f"{sps:.1f}", ret=f"{np.mean([r for r, _ in recent]):.2f}",
                            succ=f"{np.mean([s for _, s in recent]):.2f}", eps=f"{exploration.eps:.2f}",
                            refresh=False)
        if by_frames:
            bar.update(data.numel())
        finished = c["frames"] >= cfg.train.frames if by_frames else c["episodes"] >= cfg.train.episodes
        if finished:
            break
        collector.update_policy_weights_()

    bar.close()
    collector.shutdown()  # closes the training env (and its workers) too
    final = evaluate(cfg.train.final_eval_episodes)
    final.update(task=cfg.task.name, algo=cfg.algo.name, seed=cfg.seed, source=source,
                 train_episodes=c["episodes"], train_frames=c["frames"], eval_seed=EVAL_SEED,
                 eval_backend=cfg.train.eval_backend)
    write_json(run_dir / "eval.json", final)
    save_last()
    episode_log.close()
    meta.update(status="finished", finished_at=datetime.now(timezone.utc).isoformat(), episodes=c["episodes"],
                frames=c["frames"])
    write_json(run_dir / "run.json", meta)
    eval_env.close()
    for env_b in batched_eval_envs.values():
        env_b.close()
    print(f"finished {run_name}: {c['episodes']} episodes, {c['frames']} steps; eval success "
          f"{final['success_rate']:.2f} (no collision {final['no_collision_rate']:.2f}) over "
          f"{final['episodes']} episodes -> {run_dir}")
    return final


def _wandb_id(logger: Logger) -> str | None:
    experiment = getattr(logger, "experiment", None)
    return getattr(experiment, "id", None)


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
def main(cfg: DictConfig) -> None:
    hydra_cfg = HydraConfig.get()
    in_sweep = hydra_cfg.mode == RunMode.MULTIRUN
    try:
        train(cfg, Path(hydra_cfg.runtime.output_dir), in_sweep=in_sweep)
    except (ConfigError, ExpertError, checkpoint.CheckpointError) as err:
        if in_sweep:
            # Hydra records the failure against this job and reports it once the other jobs are done (an exit
            # here would take the launcher's worker, and its siblings' runs, down with it).
            raise
        # One line, no traceback: these name their own fix.
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
