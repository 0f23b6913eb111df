"""The trainer's config schema (Hydra structured config): unknown keys and wrong types fail before anything runs.

Groups in `conf/` fill these nodes: `task/`, `algo/`, `transfer/`, `env/`, `logger/`. Value checks Hydra cannot
express (a task name, a positive budget) are in `validate`.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from trl_torchrl.envs import ACTIONS, BACKENDS, KERNELS, TASKS
from trl_torchrl.envs.intersection import SETTING_BOUNDS, highway_config
from trl_torchrl.envs.paper import PAPER_CONFIG, SCHEMA_KEYS, VERSIONS
from trl_torchrl.modules import ALGOS, ATTENTION_ENCODERS, ENCODERS, SCHEDULES, attention_only


class ConfigError(ValueError):
    """A bad setting, reported in one line that names the fix."""


@dataclass
class TaskConfig:
    """The driving task the agent learns (`task/` group)."""

    name: str = "left"  # driving task: left, straight or right (ego from the south arm to exit o1, o2, o3)


@dataclass
class EnvConfig:
    """The simulator and its scene settings (`env/` group)."""

    action: str = "accel"  # action space: accel (paper eq. 21, {-5, 0, +5} m/s^2) or meta (SLOWER/IDLE/FASTER)
    version: str = "v0"  # highway-env's intersection: v0 (the paper's) or v2 (front vehicles on connected lanes too)
    num_workers: int = 1  # env processes stepped in parallel by the collector (1: exact stop-and-resume)
    backend: str = "batched"  # simulator: batched (many scenes at once; results/fidelity/) or highway (the reference)
    batch_size: Optional[int] = None  # scenes the batched backend steps at once (null: 64); highway: use num_workers
    kernel: str = "auto"  # batched backend's frame loop: numba (compiled, CPU), torch (tensor ops, any device), auto
    collector: str = "sync"  # num_workers > 1: sync (lock step, reproducible) or async (no barrier, faster; not exact)
    # the paper's settings (`envs/paper.py`, `SCHEMA_KEYS`), exposed here so that a sweep can set them by name
    duration: int = PAPER_CONFIG["duration"]  # [s] episode time limit
    simulation_frequency: int = PAPER_CONFIG["simulation_frequency"]  # [Hz] simulation steps per second; 1 decision/s
    spawn_probability: float = PAPER_CONFIG["spawn_probability"]  # chance per second that a new vehicle enters
    initial_vehicle_count: int = PAPER_CONFIG["initial_vehicle_count"]  # surrounding vehicles placed at reset
    relative: bool = False  # observe other vehicles' x, y, vx, vy relative to the ego (ego row stays absolute)
    see_behind: bool = False  # observe vehicles more than two lengths behind the ego too (highway-env's see_behind)
    time_feature: bool = False  # observe the fraction of the episode left (a 6th feature; recipe=attention sets it)
    velocity_change: bool = False  # observe each vehicle's change of velocity since the last decision (2 features)
    extra: dict[str, Any] = field(default_factory=dict)  # other highway-env keys ({observation: {vehicles_count: 9}})


@dataclass
class ExplorationConfig:
    """The epsilon-greedy schedule of the learner's own exploration."""

    eps_init: float = 1.0  # epsilon at step 0
    eps_end: float = 0.05  # epsilon after the exploration period
    steps: int = 6000  # T_exp: env steps over which epsilon decays
    schedule: str = "linear"  # linear or exponential


@dataclass
class AlgoConfig:
    """The Q-network, its DQN update and its replay (`algo/` group)."""

    name: str = "dueling"  # dqn (MLP Q-net) or dueling (value + mean-subtracted advantage heads)
    num_cells: list[int] = field(default_factory=lambda: [128, 128])  # hidden layer widths
    encoder: str = "mlp"  # mlp (flat rows), attention (ego over rows; recipe=attention), pair_attention (+ ego row)
    embed: int = 64  # attention encoder: features each vehicle row is embedded in
    heads: int = 2  # attention encoder: attention heads (they split `embed`)
    fourier: int = 0  # attention encoder: sin/cos of each feature but presence at this many octaves, appended (0: none)
    out_layers: int = 1  # attention encoder: ReLU layers (width num_cells[-1]) after the attention
    interactions: int = 0  # attention encoder: layers in which the vehicles attend over each other, before the ego
    gamma: float = 0.95  # discount factor
    lr: float = 5e-4  # Adam learning rate
    lr_end: Optional[float] = None  # learning rate reached linearly from lr over lr_decay_updates (null: constant)
    lr_decay_updates: int = 40000  # updates over which lr decays to lr_end (a run's count: results/speed/main_job.txt)
    batch_size: int = 64  # transitions per gradient step
    buffer_size: int = 15000  # replay buffer capacity (transitions)
    warmup_steps: int = 256  # env steps collected before the first update
    updates_per_step: int = 1  # gradient steps per env step (after warm-up)
    target_update: str = "hard"  # hard (copy every target_period updates) or soft (Polyak with tau)
    target_period: int = 512  # updates between hard target copies
    tau: float = 0.005  # soft-update rate
    double_dqn: bool = False  # Double DQN targets
    n_steps: int = 1  # TD target over up to n steps of the episode (rewards discounted, then gamma^n bootstrap)
    bootstrap_timeouts: bool = True  # bootstrap the TD target at the time limit (false: a time-out ends the return)
    loss: str = "l2"  # TD loss: l2 (paper eq. 8) or smooth_l1
    grad_clip: float = 10.0  # max gradient norm
    replay: str = "uniform"  # uniform, or prioritized by TD error (Schaul et al. 2016; batched backend)
    priority_alpha: float = 0.6  # prioritized: sampling probability proportional to priority^alpha
    priority_beta: float = 0.4  # prioritized: importance-weight exponent at the first update, annealed to 1
    priority_beta_updates: int = 40000  # prioritized: updates over which beta reaches 1 (as lr_decay_updates)
    average: Optional[float] = None  # EMA decay of the weights evaluated and saved as qnet (null: the online ones)
    compile: bool = True  # train.seeds runs: torch.compile the stacked update (eager, with a warning, if it fails)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)  # epsilon-greedy schedule


@dataclass
class TransferConfig:
    """Guidance by another task's expert (`transfer/` group; paper eq. 13)."""

    source: str | None = None  # source task whose expert guides learning (null: no transfer)
    checkpoint: str | None = None  # explicit expert checkpoint (overrides the lookup by source)
    experts_dir: str | None = None  # where the lookup by source searches (null: runs_dir); a shared path on clusters
    zoo: bool = True  # no run of transfer.source in runs_dir: fall back to the package zoo's agent (false: an error)
    init: str = "scratch"  # scratch: fresh student weights; expert: start from the expert's weights
    beta0: float = 0.8  # initial transfer belief (p1 at t = 0, eq. 13)
    steps: int = 3000  # T_tran: env steps over which p1 decays to 0


@dataclass
class LoggerConfig:
    """Where training metrics go besides episodes.csv (`logger/` group)."""

    backend: str = "csv"  # csv, tensorboard or wandb (episodes.csv is always written)
    project: str = "trl-torchrl"  # W&B project
    group: str | None = None  # W&B group (default: the experiment name)
    mode: str = "auto"  # W&B: online, offline or auto (online when WANDB_API_KEY is set)
    tags: list[str] = field(default_factory=list)  # extra W&B tags (task, algo, seed, source are added)


@dataclass
class TrainConfig:
    """The training budget, evaluations, checkpoints and seeds of a run."""

    episodes: int = 4000  # training budget in episodes (paper: 4000; the other episodes that end in the step that
    # reaches it are kept: up to env.batch_size - 1 more, env.num_workers - 1 on highway-env); ignored if frames > 0
    frames: int = 0  # training budget in env steps (0: use episodes)
    eval_every: int = 250  # greedy evaluation every this many training episodes (0: only at the end)
    eval_episodes: int = 50  # evaluation episodes during training
    video_every: int = 0  # a video of one greedy highway-env episode every this many evaluations and the last (0: off)
    final_eval_episodes: int = 100  # evaluation episodes at the end (eval.json)
    eval_backend: str = "highway"  # final evaluation's simulator: highway (reference) or batched; others: env.backend
    final_eval_workers: int = 2  # processes sharing a highway-env final evaluation (10+ scenes each; same metrics)
    checkpoint_every: int = 100  # write checkpoints/last.pt every this many episodes
    resume: bool = False  # continue the run in run_dir from checkpoints/last.pt
    progress: bool = True  # show a progress bar
    seeds: Optional[list[int]] = None  # train these seeds as K members of one process (batched backend); null: `seed`
    retry_failed: float = 0.0  # batched training: chance that a failed scene is played again (evaluation: never)


@dataclass
class ExperimentConfig:
    """The sweep a run belongs to (`+experiment=<name>`)."""

    name: str = ""  # set by +experiment=<name>: the W&B group, and the sweep directory runs_dir/<name>
    scale: float = 1.0  # multiplies the experiment's training budget (0.1 for a quick look; own sweep directory)


@dataclass
class Config:
    """The whole trainer config: `python -m trl_torchrl.train key=value ...` sets its fields."""

    task: TaskConfig = field(default_factory=TaskConfig)  # the driving task
    algo: AlgoConfig = field(default_factory=AlgoConfig)  # network, update and replay
    transfer: TransferConfig = field(default_factory=TransferConfig)  # expert guidance (null source: none)
    env: EnvConfig = field(default_factory=EnvConfig)  # simulator and scene settings
    logger: LoggerConfig = field(default_factory=LoggerConfig)  # csv, tensorboard or wandb
    train: TrainConfig = field(default_factory=TrainConfig)  # budget, evaluations, checkpoints, seeds
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)  # the sweep this run belongs to
    seed: int = 0  # seeds torch, the env's episode stream and the replay sampler
    device: str = "auto"  # learner device: auto (cuda when present), cpu or cuda; the env stays on CPU
    runs_dir: str = "runs"  # where runs live (and where transfer looks for experts)
    run_name: str = ""  # run directory name (default: <task>[-v2]_<algo>_<source or scratch>_seed<seed>)


def env_overrides_from(env_cfg: dict[str, Any]) -> dict[str, Any]:
    """The highway-env overrides of an `env` config node (a plain dict, as saved in checkpoints)."""
    overrides = {k: env_cfg[k] for k in SCHEMA_KEYS}
    overrides["version"] = env_cfg.get("version", "v0")  # a make_env switch; runs saved before it are v0
    extra = dict(env_cfg["extra"])
    # observation keys only: highway_config merges them into the paper's observation
    observation = {"absolute": False} if env_cfg.get("relative") else {}
    if env_cfg.get("see_behind"):
        observation["see_behind"] = True
    observation |= extra.pop("observation", {})
    if observation:
        overrides["observation"] = observation
    if env_cfg.get("time_feature"):
        overrides["time_feature"] = True  # a make_env switch (TimeLeft), not a highway-env key
    if env_cfg.get("velocity_change"):
        overrides["velocity_change"] = True  # a make_env switch (VelocityChange)
    return {**overrides, **extra}


def check_env_settings(task: str, action: str, env_cfg: dict[str, Any], backend: str) -> None:
    """Build the simulator config `backend` would build from the `env` node `env_cfg` (a plain dict, as saved in
    checkpoints), so that an unknown highway-env key, or one the batched backend does not model, raises its
    ValueError here, by name, before any env or worker starts."""
    overrides = env_overrides_from(env_cfg)
    for switch in ("time_feature", "velocity_change"):  # make_env's observation wrappers, not simulator settings
        overrides.pop(switch, None)
    if backend == "batched":
        from trl_torchrl.envs.batched.env import sim_config  # torch-only; imported when asked for

        sim_config(task, action, **overrides)  # highway_config's checks first, then the batched backend's
    else:
        highway_config(task, action, **overrides)


def _check_env_extra(cfg: Any) -> None:
    env_cfg = OmegaConf.to_container(cfg.env, resolve=True)
    try:
        check_env_settings(cfg.task.name, cfg.env.action, env_cfg, "highway")
    except ValueError as err:
        raise ConfigError(f"env.extra: {err}") from None
    batched = [k for k in ("env.backend", "train.eval_backend") if OmegaConf.select(cfg, k) == "batched"]
    if batched:  # one check serves both: the same settings on the same backend
        try:
            check_env_settings(cfg.task.name, cfg.env.action, env_cfg, "batched")
        except ValueError as err:
            raise ConfigError(f"{batched[0]}=batched with env.extra: {err} (here: {'/'.join(batched)}=highway, or "
                              "drop them from env.extra)") from None


def register() -> None:
    cs = ConfigStore.instance()
    cs.store(name="schema", node=Config)


def _one_of(value: Any, valid: tuple | list, what: str, key: str) -> None:
    if value not in valid:
        raise ConfigError(f"unknown {what} {value!r} for {key}: valid values are {', '.join(map(str, valid))}")


# Bounds of the schema's numeric fields: (test, the bound as the error states it). Tests are written so that NaN
# fails them all (a comparison with NaN is false).
_POSITIVE = (lambda v: v > 0, "> 0")
_AT_LEAST_ONE = (lambda v: v >= 1, ">= 1")
_NON_NEGATIVE = (lambda v: v >= 0, ">= 0")
_PROBABILITY = (lambda v: 0 <= v <= 1, "in [0, 1]")
_RATE = (lambda v: 0 < v <= 1, "in (0, 1]")
# Every numeric field but the training budget (train.episodes / train.frames, checked together in `validate`).
BOUNDS: dict[str, tuple[Any, str]] = {
    "seed": _NON_NEGATIVE,
    "env.num_workers": _AT_LEAST_ONE, "env.batch_size": _AT_LEAST_ONE,
    **{f"env.{key}": bound for key, bound in SETTING_BOUNDS.items()},  # the simulator's own, also checked at make
    "algo.gamma": _PROBABILITY, "algo.lr": _POSITIVE, "algo.lr_end": _NON_NEGATIVE,
    "algo.lr_decay_updates": _AT_LEAST_ONE, "algo.batch_size": _AT_LEAST_ONE,
    "algo.buffer_size": _AT_LEAST_ONE, "algo.warmup_steps": _NON_NEGATIVE, "algo.updates_per_step": _AT_LEAST_ONE,
    "algo.n_steps": _AT_LEAST_ONE, "algo.embed": _AT_LEAST_ONE, "algo.heads": _AT_LEAST_ONE,
    "algo.fourier": _NON_NEGATIVE, "algo.out_layers": _AT_LEAST_ONE, "algo.interactions": _NON_NEGATIVE,
    "algo.target_period": _AT_LEAST_ONE, "algo.tau": _RATE, "algo.grad_clip": _POSITIVE,
    "algo.priority_alpha": _PROBABILITY, "algo.priority_beta": _PROBABILITY,
    "algo.priority_beta_updates": _AT_LEAST_ONE, "algo.average": (lambda v: 0 < v < 1, "in (0, 1)"),
    "algo.exploration.eps_init": _PROBABILITY, "algo.exploration.eps_end": _PROBABILITY,
    "algo.exploration.steps": _AT_LEAST_ONE,
    "transfer.beta0": _PROBABILITY, "transfer.steps": _AT_LEAST_ONE,
    "train.eval_every": _NON_NEGATIVE, "train.eval_episodes": _AT_LEAST_ONE, "train.final_eval_episodes": _AT_LEAST_ONE,
    "train.video_every": _NON_NEGATIVE, "train.final_eval_workers": _AT_LEAST_ONE,
    "train.checkpoint_every": _AT_LEAST_ONE, "train.retry_failed": (lambda v: 0 <= v < 1, "in [0, 1)"),
    "experiment.scale": _POSITIVE,
}


@functools.cache
def _schema() -> Any:
    return OmegaConf.structured(Config)


def _check_bounds(cfg: Any) -> None:
    for key, (ok, bound) in BOUNDS.items():
        value = OmegaConf.select(cfg, key)
        if value is not None and not ok(value):  # None: an optional field left unset
            default = _yaml(OmegaConf.select(_schema(), key))
            raise ConfigError(f"{key} must be {bound}, got {value}: e.g. {key}={default} (the default)")
    cells = list(cfg.algo.num_cells)
    if not cells or not all(c >= 1 for c in cells):
        raise ConfigError(f"algo.num_cells must be one or more layer widths >= 1, got {cells}: e.g. "
                          "algo.num_cells=[128,128]")
    if cfg.algo.buffer_size < cfg.algo.batch_size:
        raise ConfigError(f"algo.buffer_size ({cfg.algo.buffer_size}) must hold at least one batch of "
                          f"algo.batch_size ({cfg.algo.batch_size}): raise algo.buffer_size or lower algo.batch_size")


def _check_seeds(cfg: Any) -> None:
    if cfg.train.seeds is None:
        return
    seeds = list(cfg.train.seeds)
    if not seeds:
        raise ConfigError("train.seeds is empty: list the seeds to train, e.g. train.seeds=[0,1,2], or drop it")
    twice = sorted({s for s in seeds if seeds.count(s) > 1})
    if twice:
        raise ConfigError(f"train.seeds lists {', '.join(map(str, twice))} more than once: give each seed once")
    if min(seeds) < 0:
        raise ConfigError(f"train.seeds must be >= 0, got {min(seeds)}: e.g. train.seeds=[0,1,2]")
    if cfg.env.backend == "highway":
        raise ConfigError("train.seeds trains its seeds in one process on env.backend=batched: add "
                          "env.backend=batched, or run one highway-env process per seed with a Hydra multirun "
                          f"-m seed={','.join(map(str, seeds))}")


BATCHED_SCENES = 64  # the batched backend's default batch: enough scenes to keep its kernel busy


def scenes(env: Any) -> int:
    """Scenes per collector batch on the batched backend: `env.batch_size`, or BATCHED_SCENES when unset."""
    return BATCHED_SCENES if env.batch_size is None else env.batch_size


def _unknown_key(path: str, key: str, schema: Any) -> ConfigError:
    near = difflib.get_close_matches(str(key), [str(k) for k in schema], n=1)
    fix = f"did you mean {path}{near[0]}?" if near else f"{path[:-1] or 'the config'} has no such field"
    return ConfigError(f"unknown config key {path}{key}: {fix} (python -m trl_torchrl.train --help lists them)")


def _check_known_keys(cfg: Any, schema: Any = None, path: str = "") -> None:
    """Hydra lets a `+key=value` override add a key the schema does not declare: a typo of a field (`+train.episode`)
    would then be ignored and the run go on with the default."""
    if schema is None:
        cfg, schema = OmegaConf.to_container(cfg, resolve=False), _schema()  # unresolved: interpolations stay text
    if not dataclasses.is_dataclass(OmegaConf.get_type(schema)):
        return  # a free-form dict (env.extra) or a leaf
    for key, value in cfg.items():
        if key not in schema:
            raise _unknown_key(path, key, schema)
        if isinstance(value, dict) and OmegaConf.is_dict(schema[key]):
            _check_known_keys(value, schema[key], f"{path}{key}.")


def _yaml(value: Any) -> str:
    """A value as a command-line override writes it (null, true, 0.5, [0,1])."""
    if isinstance(value, (list, tuple)):
        return f"[{','.join(map(_yaml, value))}]"
    return "null" if value is None else str(value).lower() if isinstance(value, bool) else str(value)


_CONFIG_FLAGS = ("--config-path", "-cp", "--config-name", "-cn", "--config-dir", "-cd")
_NOT_A_RUN = ("-sc", "--shell-completion")  # shell completion: its value (install=bash) is no override
_VALUED_FLAGS = ("-c", "--cfg", "-p", "--package", "-i", "--info", "--experimental-rerun")


def override_error(argv: list[str], config_dir: str | Path) -> str | None:
    """The one-line error of a command-line override that Hydra would stop on with a multi-line one of its own (for
    a mistyped key, one that suggests the `+key=` which only defers the error): an unknown key, a value of the wrong
    type, a config group option that `config_dir` does not hold. None when they are fine, and where this does not
    judge: another config or search path, shell completion, a key added with `+` or deleted with `~`, a sweep other
    than a list of choices, and what it does not model (an index into a list, a dict for a node): Hydra's own error
    then."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    if any(a.split("=", 1)[0] in _CONFIG_FLAGS + _NOT_A_RUN or a.lstrip("+").startswith("hydra.searchpath")
           for a in argv):
        return None  # another primary config, groups beyond conf/, or no run at all
    # overrides are key=value or ~key; the flags and their values (-m, --cfg job, --info defaults) are not
    values = {i + 1 for i, a in enumerate(argv) if a in _VALUED_FLAGS}
    args = [a for i, a in enumerate(argv) if i not in values and not a.startswith("-") and ("=" in a or a[:1] == "~")]
    try:
        overrides = OverridesParser.create().parse_overrides(args)
    except Exception:  # Hydra's own syntax error says it best
        return None
    groups = {p.name: sorted(f.stem for f in p.glob("*.yaml")) for p in Path(config_dir).iterdir() if p.is_dir()}
    for o in overrides:
        try:
            _check_override(o, groups)
        except ConfigError as err:
            return str(err)
        except Exception:  # noqa: BLE001 - not modelled here (see the docstring): Hydra reports it
            continue
    return None


def _check_override(o: Any, groups: dict[str, list[str]]) -> None:
    from hydra.core.override_parser.types import ChoiceSweep
    from omegaconf.errors import ValidationError

    key, value = o.key_or_group, o.value()
    values = value.list if isinstance(value, ChoiceSweep) else None if o.is_sweep_override() else [value]
    if key.startswith("hydra") or o.package is not None or values is None or o.is_delete():
        return
    if key in groups:
        for v in values:
            for option in v if isinstance(v, list) else [v]:  # a list: several options merged (Hydra allows it)
                if not isinstance(option, str):
                    raise ConfigError(f"{key}={_yaml(option)}: {key} is a config group: give one of its options, "
                                      f"{', '.join(groups[key])}")
                _one_of(option, groups[key], f"{key} config", key)
        return
    if o.is_add() or o.is_force_add():
        return  # a key the schema lacks is named once composed (_check_known_keys)
    node, path = _schema(), ""
    for part in key.split(".")[:-1]:
        if not dataclasses.is_dataclass(OmegaConf.get_type(node)):
            return  # into a free-form dict (env.extra) or a list
        if part not in node:
            raise _unknown_key(path, part, node)
        node, path = node[part], f"{path}{part}."
        if not OmegaConf.is_config(node):
            return  # a field of a value (algo.lr.foo)
    last = key.rsplit(".", 1)[-1]
    if dataclasses.is_dataclass(OmegaConf.get_type(node)) and last not in node:
        raise _unknown_key(path, last, node)
    for v in values:
        try:
            OmegaConf.update(OmegaConf.structured(Config), key, v, merge=True)  # not the cached schema
        except ValidationError as err:
            default = OmegaConf.select(_schema(), key)
            example = "" if default is None or OmegaConf.is_config(default) else \
                f": e.g. {key}={_yaml(default)} (the default)"
            given = _yaml(v) if isinstance(value, ChoiceSweep) else o.input_line.split("=", 1)[1]
            raise ConfigError(f"{key}={given}: {err.msg.splitlines()[0]}{example}") from None


def validate(cfg: Any) -> None:
    """Checks that the schema's types cannot express; raises ConfigError with the fix."""
    _check_known_keys(cfg)
    _one_of(cfg.task.name, tuple(TASKS), "task", "task")
    _one_of(cfg.algo.name, ALGOS, "algo", "algo")
    _one_of(cfg.env.action, ACTIONS, "action space", "env.action")
    _one_of(cfg.env.version, tuple(VERSIONS), "intersection version", "env.version")
    _one_of(cfg.env.backend, tuple(BACKENDS), "backend", "env.backend")
    if cfg.env.backend == "batched" and cfg.env.num_workers != 1:
        raise ConfigError("env.backend=batched steps env.batch_size scenes in one process: drop env.num_workers")
    if cfg.env.backend == "highway" and cfg.env.batch_size not in (None, 1):
        raise ConfigError("env.batch_size is for env.backend=batched; highway-env scales with env.num_workers=N")
    _one_of(cfg.env.kernel, KERNELS, "kernel", "env.kernel")
    if cfg.env.backend == "highway" and cfg.env.kernel != "auto":
        raise ConfigError("env.kernel picks the batched backend's frame loop: add env.backend=batched or drop it")
    if cfg.env.backend == "highway" and cfg.algo.n_steps > 1:
        raise ConfigError("algo.n_steps > 1 trains on the batched backend: add env.backend=batched, or drop "
                          "algo.n_steps")
    _one_of(cfg.algo.replay, ("uniform", "prioritized"), "replay", "algo.replay")
    if cfg.env.backend == "highway" and cfg.algo.replay != "uniform":
        raise ConfigError("algo.replay=prioritized trains on the batched backend: add env.backend=batched, or drop "
                          "algo.replay")
    if cfg.env.backend == "highway" and cfg.train.retry_failed:
        raise ConfigError("train.retry_failed replays scenes of the batched backend: add env.backend=batched, or drop "
                          "train.retry_failed")
    _one_of(cfg.env.collector, ("sync", "async"), "collector", "env.collector")
    if cfg.env.collector == "async" and (cfg.env.backend != "highway" or cfg.env.num_workers < 2):
        raise ConfigError("env.collector=async steps env.num_workers >= 2 highway-env processes on their own: set "
                          "env.num_workers=2 (or more) on env.backend=highway, or drop env.collector")
    _one_of(cfg.train.eval_backend, tuple(BACKENDS), "evaluation backend", "train.eval_backend")
    _one_of(cfg.algo.encoder, ENCODERS, "encoder", "algo.encoder")
    if cfg.algo.encoder in ATTENTION_ENCODERS and cfg.algo.embed % cfg.algo.heads:
        raise ConfigError(f"algo.embed ({cfg.algo.embed}) must split evenly over algo.heads ({cfg.algo.heads}): "
                          "e.g. algo.embed=64 algo.heads=2")
    ignored = [f"algo.{k}" for k in attention_only(cfg.algo)]
    if cfg.algo.encoder not in ATTENTION_ENCODERS and ignored:
        raise ConfigError(f"{', '.join(ignored)} set for the attention encoder, but algo.encoder={cfg.algo.encoder}: "
                          "add recipe=attention (or algo.encoder=attention), or drop them")
    _one_of(cfg.algo.target_update, ("hard", "soft"), "target update", "algo.target_update")
    _one_of(cfg.algo.loss, ("l2", "smooth_l1"), "loss", "algo.loss")
    _one_of(cfg.algo.exploration.schedule, SCHEDULES, "schedule", "algo.exploration.schedule")
    _one_of(cfg.logger.backend, ("csv", "tensorboard", "wandb"), "logger", "logger")
    _one_of(cfg.logger.mode, ("auto", "online", "offline"), "W&B mode", "logger.mode")
    _one_of(cfg.transfer.init, ("scratch", "expert"), "transfer init", "transfer.init")
    _one_of(cfg.device, ("auto", "cpu", "cuda"), "device", "device")
    if cfg.transfer.source is not None:
        _one_of(cfg.transfer.source, tuple(TASKS), "source task", "transfer.source")
    if cfg.train.frames < 0 or (cfg.train.frames == 0 and cfg.train.episodes <= 0):
        raise ConfigError(
            f"the training budget must be positive: set train.episodes=N (got {cfg.train.episodes}) "
            f"or train.frames=N (got {cfg.train.frames})"
        )
    _check_bounds(cfg)
    _check_seeds(cfg)
    _check_env_extra(cfg)
