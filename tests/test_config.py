"""The trainer's config in-process: Hydra composes it against the schema, `validate` rejects bad values in one line.

The CLI's side (the line printed as `error: ...`, exit status 2) is
tests/test_train.py::test_bad_input_is_one_clear_line.
"""

from __future__ import annotations

import dataclasses
import typing

import pytest
from conftest import REPO
from hydra import compose, initialize_config_dir
from hydra.errors import HydraException

from trl_torchrl import config
from trl_torchrl.config import ConfigError, validate

config.register()


def composed(*overrides: str):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def rejected(*overrides: str) -> str:
    with pytest.raises(ConfigError) as err:
        validate(composed(*overrides))
    message = str(err.value)
    assert "\n" not in message  # printed as one line by the CLI
    return message


@pytest.mark.parametrize("overrides", [
    [], ["recipe=paper"], ["algo=dqn"], ["env.backend=batched", "env.batch_size=4", "train.eval_backend=batched"],
    # the bounds themselves are allowed
    ["algo.gamma=0"], ["algo.gamma=1"], ["algo.tau=1"], ["algo.warmup_steps=0"], ["train.eval_every=0"],
    ["algo.exploration.eps_init=0", "algo.exploration.eps_end=1"], ["env.spawn_probability=0"],
    ["env.spawn_probability=1"], ["env.initial_vehicle_count=0"], ["algo.buffer_size=64", "algo.batch_size=64"],
    ["transfer.beta0=0"], ["train.frames=100", "train.episodes=0"],
    ["env.backend=batched", "env.batch_size=4", "train.seeds=[0,1,2]"],
    ["+env.extra={duration: 15}"],  # env.extra is free-form: highway-env's own keys
])
def test_good_configs_validate(overrides):
    validate(composed(*overrides))
    assert config.override_error(overrides, REPO / "conf") is None  # nor stopped on the command line


@pytest.mark.parametrize("argv,message", [
    (["task=uturn"], "unknown task config 'uturn' for task: valid values are left, right, straight"),
    (["-m", "algo=dqn,ppo"], "unknown algo config 'ppo' for algo: valid values are dqn, dueling"),
    (["train.episodez=3"], "unknown config key train.episodez: did you mean train.episodes? (python -m "
                           "trl_torchrl.train --help lists them)"),  # not Hydra's "use +train.episodez=3"
    (["algo.exploration.epsinit=1"], "unknown config key algo.exploration.epsinit: did you mean "
                                     "algo.exploration.eps_init?"),
    (["train.episodes=many"], "train.episodes=many: Value 'many' of type 'str' could not be converted to Integer: "
                              "e.g. train.episodes=4000 (the default)"),
    (["-m", "algo.lr=0.001,fast"], "algo.lr=fast: Value 'fast' of type 'str' could not be converted to Float"),
    (["algo.compile=maybe"], "e.g. algo.compile=true (the default)"),
    (["algo.updates_per_step=x"], "e.g. algo.updates_per_step=1 (the default)"),  # 1, not true (1 == True)
    (["train.seeds=[a,b]"], "train.seeds=[a,b]: Value 'a' of type 'str' could not be converted to Integer"),
    (["task=null"], "task=null: task is a config group: give one of its options, left, right, straight"),
    (["algo.lrr=1", "--cfg", "job"], "unknown config key algo.lrr"),  # a flag's value is no override
])
def test_a_bad_override_is_named_in_one_line_before_hydra_composes(argv, message):
    error = config.override_error(argv, REPO / "conf")
    assert message in error and "\n" not in error


@pytest.mark.parametrize("argv", [
    ["hydra.run.dir=x", "+algo.foo=1", "seed=range(3)", "~recipe", "+experiment=paper_training"],
    ["hydra.searchpath=[file:///elsewhere]", "task=mine"],  # groups beyond conf/
    ["--config-name", "other", "algo.lrr=1"],  # another primary config
    ["-sc", "install=bash"],  # shell completion: no run
    # not modelled here, so left to Hydra's own error: a dict for a node, an index, a field of a value
    ["train={episodez: 3}"], ["train.seeds.0=5"], ["algo.lr.foo=1"],
])
def test_what_the_override_check_does_not_judge_goes_to_hydra(argv):
    assert config.override_error(argv, REPO / "conf") is None


@pytest.mark.parametrize("overrides,message", [
    (["algo.lr=-1"], "algo.lr must be > 0, got -1.0: e.g. algo.lr=0.0005 (the default)"),
    (["algo.lr=0"], "algo.lr must be > 0"),
    (["algo.lr=nan"], "algo.lr must be > 0, got nan"),
    (["algo.gamma=1.5"], "algo.gamma must be in [0, 1], got 1.5: e.g. algo.gamma="),
    (["algo.gamma=-0.1"], "algo.gamma must be in [0, 1]"),
    (["algo.batch_size=0"], "algo.batch_size must be >= 1, got 0"),
    (["algo.buffer_size=0"], "algo.buffer_size must be >= 1"),
    (["algo.buffer_size=32", "algo.batch_size=64"],
     "algo.buffer_size (32) must hold at least one batch of algo.batch_size (64): raise algo.buffer_size"),
    (["algo.warmup_steps=-1"], "algo.warmup_steps must be >= 0, got -1"),
    (["algo.updates_per_step=0"], "algo.updates_per_step must be >= 1"),
    (["algo.target_period=0"], "algo.target_period must be >= 1"),
    (["algo.tau=0"], "algo.tau must be in (0, 1], got 0.0"),
    (["algo.tau=1.5"], "algo.tau must be in (0, 1]"),
    (["algo.grad_clip=0"], "algo.grad_clip must be > 0"),
    (["algo.num_cells=[]"], "algo.num_cells must be one or more layer widths >= 1, got []"),
    (["algo.num_cells=[64,0]"], "algo.num_cells must be one or more layer widths >= 1, got [64, 0]"),
    (["algo.exploration.eps_init=1.5"], "algo.exploration.eps_init must be in [0, 1]"),
    (["algo.exploration.eps_end=-0.1"], "algo.exploration.eps_end must be in [0, 1]"),
    (["algo.exploration.steps=0"], "algo.exploration.steps must be >= 1"),
    (["env.duration=0"], "env.duration must be > 0, finite, got 0: e.g. env.duration="),
    (["env.simulation_frequency=0"], "env.simulation_frequency must be >= 1"),
    (["env.spawn_probability=1.2"], "env.spawn_probability must be in [0, 1], got 1.2"),
    (["env.initial_vehicle_count=-1"], "env.initial_vehicle_count must be >= 0"),
    (["env.backend=highway", "env.num_workers=0"], "env.num_workers must be >= 1"),
    (["env.backend=batched", "env.batch_size=0"], "env.batch_size must be >= 1"),
    (["train.eval_every=-1"], "train.eval_every must be >= 0"),
    (["train.eval_episodes=0"], "train.eval_episodes must be >= 1"),
    (["train.final_eval_episodes=0"], "train.final_eval_episodes must be >= 1"),
    (["train.checkpoint_every=0"], "train.checkpoint_every must be >= 1"),
    (["transfer.beta0=2"], "transfer.beta0 must be in [0, 1], got 2.0"),
    (["transfer.steps=0"], "transfer.steps must be >= 1"),
    (["experiment.scale=0"], "experiment.scale must be > 0"),
    (["seed=-1"], "seed must be >= 0, got -1: e.g. seed=0 (the default)"),
    (["train.episodes=0"], "the training budget must be positive: set train.episodes=N"),
    (["train.frames=-1"], "the training budget must be positive"),
    (["train.seeds=[]"], "train.seeds is empty: list the seeds to train, e.g. train.seeds=[0,1,2], or drop it"),
    (["env.backend=batched", "train.seeds=[0,1,1]"], "train.seeds lists 1 more than once"),
    (["env.backend=batched", "train.seeds=[0,-1]"], "train.seeds must be >= 0, got -1"),
    (["env.backend=highway", "train.seeds=[0,1]"], "add env.backend=batched, or run one highway-env process per seed "
                                                   "with a Hydra multirun -m seed=0,1"),
    (["transfer.source=north"], "valid values are left, straight, right"),
    (["env.backend=highway", "env.collector=async"],
     "env.collector=async steps env.num_workers >= 2 highway-env processes"),
    (["env.collector=eager"], "valid values are sync, async"),
    (["env.backend=batched", "env.kernel=cuda"], "valid values are auto, numba, torch"),
    (["env.backend=highway", "env.kernel=numba"],
     "env.kernel picks the batched backend's frame loop: add env.backend=batched"),
    (["env.backend=highway", "algo.replay=prioritized"], "algo.replay=prioritized trains on the batched backend"),
    (["algo.replay=ranked"], "unknown replay 'ranked' for algo.replay: valid values are uniform, prioritized"),
    (["algo.priority_alpha=1.5"], "algo.priority_alpha must be in [0, 1], got 1.5"),
    (["algo.average=1"], "algo.average must be in (0, 1), got 1.0: e.g. algo.average=null (the default)"),
    (["algo.lr_end=-1"], "e.g. algo.lr_end=null (the default)"),
    (["train.retry_failed=1"], "train.retry_failed must be in [0, 1), got 1.0"),
    (["env.backend=highway", "train.retry_failed=0.5"], "train.retry_failed replays scenes of the batched backend"),
    (["algo.fourier=-1"], "algo.fourier must be >= 0, got -1"),
    (["algo.out_layers=0"], "algo.out_layers must be >= 1, got 0"),
    (["recipe=paper", "algo.fourier=4"],
     "algo.fourier set for the attention encoder, but algo.encoder=mlp: add recipe=attention"),
    (["recipe=paper", "algo.embed=32", "algo.interactions=1"], "algo.embed, algo.interactions set for the attention"),
    (["algo.interactions=-1"], "algo.interactions must be >= 0, got -1"),
    # Hydra's error for a mistyped `train.episode=4` suggests `+train.episode=4`, which adds the key: refused here
    (["+train.episode=4"], "unknown config key train.episode: did you mean train.episodes?"),
    (["+algo.exploration.stepz=2"], "unknown config key algo.exploration.stepz: did you mean algo.exploration.steps?"),
    (["+colour=1"], "unknown config key colour: the config has no such field"),
])
def test_bad_values_are_one_line_naming_the_field(overrides, message):
    assert message in rejected(*overrides)


@pytest.mark.parametrize("overrides,message", [
    (["+env.extra.foo=1"], "env.extra: unknown highway-env config key(s) foo: valid keys are "),
    (["env.backend=highway", "+env.extra.foo=1"], "env.extra: unknown highway-env config key(s) foo"),
    (["+env.extra.destination=o2"], "env.extra: config key 'destination' is set by make_env"),
    (["+env.extra.policy_frequency=2"], "env.backend=batched with env.extra: the batched backend does not model "
                                        "policy_frequency"),
    (["+env.extra.observation.features=[x,y]"], "does not model observation.features"),
    (["env.backend=highway", "+env.extra.policy_frequency=2", "train.eval_backend=batched"],
     "(here: train.eval_backend=highway, or drop them from env.extra)"),
])
def test_env_extra_is_checked_before_anything_runs(overrides, message):
    assert message in rejected(*overrides)


def test_env_extra_the_backends_model_validates():
    validate(composed("env.backend=highway", "+env.extra.policy_frequency=2"))  # highway-env takes any of its keys
    validate(composed("+env.extra.observation.vehicles_count=10", "+env.extra.collision_reward=-2"))  # batched too
    validate(composed("recipe=attention"))  # time_feature: a make_env switch, not a simulator setting


def test_every_schema_class_and_field_says_what_it_is():
    import inspect

    for cls in (config.Config, *{type(f.default_factory()) for f in dataclasses.fields(config.Config)
                                  if f.default_factory is not dataclasses.MISSING}, config.ExplorationConfig):
        assert cls.__doc__ and not cls.__doc__.startswith(f"{cls.__name__}("), f"{cls.__name__}: add a docstring"
        assert "\n" not in cls.__doc__.strip(), f"{cls.__name__}: one line"
        lines = inspect.getsource(cls).splitlines()
        for f in dataclasses.fields(cls):
            line = next(line for line in lines if line.lstrip().startswith(f"{f.name}: "))
            assert "  # " in line, f"{cls.__name__}.{f.name}: add a one-line comment"


@pytest.mark.parametrize("overrides,message", [
    (["task=uturn"], "Could not find 'task/uturn'"),
    (["algo=ppo"], "Could not find 'algo/ppo'"),
    (["logger=mlflow"], "Could not find 'logger/mlflow'"),
    (["train.episodez=3"], "Key 'episodez' not in 'TrainConfig'"),
    (["train.episodes=many"], "Value 'many' of type 'str' could not be converted to Integer"),
])
def test_unknown_groups_keys_and_wrong_types_fail_to_compose(overrides, message):
    with pytest.raises(HydraException) as err:
        composed(*overrides)
    assert message in f"{err.value} {err.value.__cause__}"


def _numeric_fields(node: type, prefix: str = "") -> list[str]:
    """Dotted keys of the int and float fields of a schema dataclass, nested ones included."""
    keys = []
    hints = typing.get_type_hints(node)
    for f in dataclasses.fields(node):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            keys += _numeric_fields(kind, f"{prefix}{f.name}.")
        elif kind in (int, float):
            keys.append(prefix + f.name)
    return keys


def test_every_numeric_field_of_the_schema_has_a_bound():
    # a field added to the schema without a bound fails here; the budget pair is checked together in `validate`
    unchecked = set(_numeric_fields(config.Config)) - set(config.BOUNDS) - {"train.episodes", "train.frames"}
    assert not unchecked, f"add these to config.BOUNDS: {sorted(unchecked)}"
    assert "algo.lr" in config.BOUNDS and "env.duration" in config.BOUNDS


def test_attention_width_must_split_over_its_heads():
    with pytest.raises(ConfigError, match="split evenly"):
        validate(composed("algo.embed=30", "algo.heads=4"))
    validate(composed("algo.embed=32", "algo.heads=4"))


def test_warmstart_is_the_three_rules_from_the_experts_weights():
    default, warm = composed("transfer.source=straight"), composed("transfer=warmstart", "transfer.source=straight")
    assert warm.transfer.init == "expert" and default.transfer.init == "scratch"
    rules = ("beta0", "steps", "source", "zoo")
    assert {k: warm.transfer[k] for k in rules} == {k: default.transfer[k] for k in rules}  # eq. 13 unchanged
    assert warm.algo.exploration.eps_init == 0.2 and default.algo.exploration.eps_init == 1.0
    assert warm.algo.average == 0.9995 and default.algo.average is None  # it ends with its weights' average
    # with another algo too; a command-line epsilon still wins
    assert composed("transfer=warmstart", "algo=dqn").algo.exploration.eps_init == 0.2
    assert composed("transfer=warmstart", "algo.exploration.eps_init=0.3").algo.exploration.eps_init == 0.3
    validate(warm)


def test_observation_switches_and_extra_observation_keys_combine():
    """env.relative, env.see_behind and env.extra.observation each set their key; none drops another's."""
    from trl_torchrl.envs.intersection import highway_config
    from trl_torchrl.envs.paper import PAPER_CONFIG

    cfg = composed("env.relative=true", "env.see_behind=true", "+env.extra.observation.vehicles_count=10").env
    overrides = config.env_overrides_from(cfg)
    assert overrides["observation"] == {"absolute": False, "see_behind": True, "vehicles_count": 10}
    observation = highway_config("left", observation=overrides["observation"])["observation"]
    assert observation == {**PAPER_CONFIG["observation"], "absolute": False, "see_behind": True, "vehicles_count": 10}
    assert "observation" not in config.env_overrides_from(composed().env)
