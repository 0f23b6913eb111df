"""Shared helpers: run the real CLI on tiny budgets."""

from __future__ import annotations

import contextlib
import csv
import fcntl
import io
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
# A few short episodes: 5 s scenes, updates from the 8th step, evaluation on 2 scenes.
TINY = ["train.episodes=4", "env.duration=5", "algo.warmup_steps=8", "train.eval_every=2", "train.eval_episodes=2",
        "train.final_eval_episodes=2", "train.checkpoint_every=2", "train.progress=false", "algo.batch_size=16"]
# The batched backend (the default) with 4 scenes: a few episodes per collector batch, not 64; its stacked learner
# eager (compiling outlasts these runs; test_members tests the compiled update).
SCENES = ["env.batch_size=4", "algo.compile=false"]


def tiny_args(overrides: tuple[str, ...]) -> list[str]:
    """TINY for a run with these overrides: 4 scenes, unless it runs highway-env (which batches by env.num_workers)."""
    return [*TINY, *([] if "env.backend=highway" in overrides else SCENES)]


def cli(module: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "WANDB_SILENT": "true", "HYDRA_FULL_ERROR": "0"}
    env.pop("WANDB_API_KEY", None)
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=cwd or REPO,
                          env=env, timeout=600)


def train_cli(runs_dir: Path, *overrides: str, tiny: bool = True) -> subprocess.CompletedProcess:
    """The trainer as a user runs it: a process (for what the command line itself does)."""
    return cli("trl_torchrl.train", f"runs_dir={runs_dir}", *(tiny_args(overrides) if tiny else []), *overrides)


def ctrl_c_train(args: list[str], ready: list[Path], settle_s: float = 0.0) -> tuple[int, str]:
    """`python -m trl_torchrl.train ARGS` in a process group of its own, sent SIGINT as a terminal's Ctrl-C sends it
    (to the trainer and every worker) `settle_s` after the files in `ready` exist: its exit status and stderr."""
    proc = subprocess.Popen([sys.executable, "-m", "trl_torchrl.train", *args], cwd=REPO, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env={**os.environ, "WANDB_SILENT": "true"}, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while not all(p.exists() for p in ready) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.5)
        time.sleep(settle_s)
        assert proc.poll() is None, "the run ended before it was interrupted"
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:  # never leave a long run behind
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, err


def train(runs_dir: Path, *overrides: str, tiny: bool = True) -> subprocess.CompletedProcess:
    """The trainer in this process, as `python -m trl_torchrl.train <overrides>` runs it: the config composed by
    Hydra, the run directory its `hydra.run.dir`, the one-line errors as exit status 2 (no process start per run)."""
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    from trl_torchrl import checkpoint
    from trl_torchrl.config import ConfigError
    from trl_torchrl.runs import ExpertError
    from trl_torchrl.train import CONFIG_PATH
    from trl_torchrl.train import train as run_training

    args = [f"runs_dir={runs_dir}", *(tiny_args(overrides) if tiny else []), *overrides]
    out, err, code = io.StringIO(), io.StringIO(), 0
    threads = torch.get_num_threads()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            with initialize_config_dir(config_dir=CONFIG_PATH, version_base="1.3"):
                cfg = compose("config", overrides=args, return_hydra_config=True)
            run_dir = Path(cfg.hydra.run.dir)
            with open_dict(cfg):
                del cfg["hydra"]
            run_training(cfg, run_dir)
        except (ConfigError, ExpertError, checkpoint.CheckpointError) as error:
            print(f"error: {error}", file=sys.stderr)
            code = 2
        finally:
            torch.set_num_threads(threads)  # the trainer pins one thread for its process
    return subprocess.CompletedProcess(["trl_torchrl.train", *args], code, out.getvalue(), err.getvalue())


# Run with pytest-xdist (`-n 2 --dist loadgroup`): the tests of a costly module- or session-scoped fixture share one
# worker, so it is built once, not once per worker.
SHARED_FIXTURES = ("tiny_sweep", "ray_head", "expert_runs")


def zoo_greedy(name: str, task: str, scenes: int):
    """The shipped zoo network `name` as a greedy policy on a batched env of `scenes` evaluation scenes of `task`, in
    the env settings it was trained with: (policy, env, path); the test is skipped where the zoo lacks it."""
    from trl_torchrl.evaluation import checkpoint_policy

    path = REPO / "trl_torchrl" / "zoo" / name
    if not path.exists():
        pytest.skip(f"the shipped zoo has no {path.name}")
    torch.set_num_threads(1)
    env, policy, _ = checkpoint_policy(path, task, scenes, "batched")
    return policy, env, path


def pytest_configure(config):
    if os.environ.get("PYTEST_XDIST_WORKER"):
        torch.set_num_threads(1)  # a core per worker: more OpenMP threads only contend with the other worker


@pytest.hookimpl(tryfirst=True)  # before xdist reads the groups
def pytest_collection_modifyitems(items):
    for item in items:
        shared = [f for f in SHARED_FIXTURES if f in getattr(item, "fixturenames", ())]
        if shared:
            item.add_marker(pytest.mark.xdist_group(shared[0]))


@pytest.fixture
def bad_input(capsys):
    """`with bad_input("regex"):` the block stops as a benchmark stops on bad input: exit status 2 and one line,
    `error: ...`, on stderr that matches the regex."""

    @contextlib.contextmanager
    def stops(pattern: str):
        capsys.readouterr()
        with pytest.raises(SystemExit) as stop:
            yield
        said = capsys.readouterr().err.strip().splitlines()
        assert stop.value.code == 2 and len(said) == 1 and said[0].startswith("error: "), (stop.value.code, said)
        assert re.search(pattern, said[0]), said[0]

    return stops


def rows(path: Path, drop=("wall_time",)) -> list[dict]:
    with path.open() as f:
        return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(f)]


@pytest.fixture(scope="session", autouse=True)
def numba_kernel_cached(tmp_path_factory):
    """The batched backend's numba kernel compiled into numba's cache before any test, by one worker at a time: on a
    cold cache (a fresh clone) the others, and every trainer process the tests start, then load it in seconds
    instead of each compiling it for minutes."""
    from trl_torchrl.envs import make_env

    root = tmp_path_factory.getbasetemp()
    lock = (root.parent if os.environ.get("PYTEST_XDIST_WORKER") else root) / "numba-kernel.lock"
    with lock.open("w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        make_env("left", backend="batched", batch_size=1, seed=0, kernel="numba").rollout(1)
        fcntl.flock(f, fcntl.LOCK_UN)


@pytest.fixture(scope="session")
def expert_runs(tmp_path_factory) -> Path:
    """Tiny finished dueling and dqn runs on `straight`, as experts for transfer tests."""
    runs = tmp_path_factory.mktemp("experts")
    for algo in ("dueling", "dqn"):
        out = train(runs, "task=straight", f"algo={algo}")
        assert out.returncode == 0, out.stderr
    return runs
