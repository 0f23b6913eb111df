"""Sweeps through the Hydra launchers of conf/hydra/launcher/: Ray against a real local cluster, submitit's local
executor for the SLURM path, and the one-line errors for a missing extra and a Ray address that does not answer."""

from __future__ import annotations

import glob
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from conftest import REPO, SCENES, TINY, ctrl_c_train
from omegaconf import OmegaConf
from setuptools.config.pyprojecttoml import read_configuration

from trl_torchrl.errors import python
from trl_torchrl.launchers import LauncherError, check_launcher, requested_extra_error

SWEEP = [*TINY, *SCENES, "seed=0,1"]


def run_cli(*args: str, env: dict | None = None, timeout: float = 300, prelude: str = ""
            ) -> subprocess.CompletedProcess:
    """`python -m trl_torchrl.train -m ARGS` (a sweep), after `prelude` (Python run first in that process)."""
    full_env = {**os.environ, "WANDB_SILENT": "true", "HYDRA_FULL_ERROR": "0", **(env or {})}
    full_env.pop("WANDB_API_KEY", None)
    code = (f"{prelude}\nimport runpy, sys\nsys.argv[0] = 'train'\n"
            "runpy.run_module('trl_torchrl.train', run_name='__main__')")
    return subprocess.run([sys.executable, "-c", code, "-m", *args], check=False, capture_output=True, text=True,
                          cwd=REPO, env=full_env, timeout=timeout)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def assert_finished(runs: Path, seeds=(0, 1)) -> None:
    for seed in seeds:
        run = runs / f"left_dueling_scratch_seed{seed}"
        assert json.loads((run / "run.json").read_text())["status"] == "finished"
        assert (run / "eval.json").is_file() and (run / "checkpoints" / "best.pt").is_file()


def test_a_sweep_job_s_bad_input_is_its_one_line_not_a_traceback(tmp_path):
    out = run_cli(f"runs_dir={tmp_path}", "transfer.source=straight", "transfer.zoo=false", *TINY, *SCENES, "seed=0,1")
    assert out.returncode == 1, out.stderr[-3000:]  # Hydra's status for a failed job
    assert "Traceback" not in out.stderr, out.stderr[-3000:]
    lines = out.stderr.splitlines()
    assert any(line.startswith(f"error: no finished dueling run of task 'straight' under {tmp_path}")
               for line in lines), out.stderr[-3000:]
    for seed in (0, 1):  # every failed job is named, not only the first, which Hydra reports at the end
        assert sum(line.startswith("job ") and f"seed={seed}" in line and "failed: no finished dueling run" in line
                   for line in lines) == 1, out.stderr[-3000:]


def test_ctrl_c_stops_a_sweep_with_one_line(tmp_path):
    # the process group, as a terminal's Ctrl-C signals it: the sweep's process and the joblib launcher's workers
    args = ["-m", f"runs_dir={tmp_path}", *SWEEP, "train.episodes=100000", "train.checkpoint_every=1"]
    status, err = ctrl_c_train(args, [tmp_path / f"left_dueling_scratch_seed{seed}" / "checkpoints" / "last.pt"
                                      for seed in (0, 1)])
    assert status == 130 and "Traceback" not in err and "leaked" not in err, err[-3000:]
    assert err.strip().splitlines()[-1] == (
        f"interrupted: {python()} -m trl_torchrl.train {' '.join(args)} again continues the sweep: its finished runs "
        "are skipped, its stopped ones resume from their last checkpoint")


# -- Ray ----------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ray_head():
    """A Ray head on this machine (`ray start --head --block`): its address and the environment a driver needs to
    join it; stopped with its own SIGTERM handler. `ray start` turns on token authentication, and Ray >= 2.61 no
    longer makes the token itself: the head and its drivers share one through RAY_AUTH_TOKEN (nothing is written to
    ~/.ray)."""
    pytest.importorskip("hydra_plugins.hydra_ray_launcher", reason="needs pip install 'trl-torchrl[ray]'")
    port = free_port()
    token = {"RAY_AUTH_TOKEN": secrets.token_hex(32)}
    temp_dir = tempfile.mkdtemp(prefix="trlray")  # short: Ray's unix sockets live under it (108-byte limit)
    log = Path(temp_dir) / "head.log"
    with log.open("w") as log_file:  # the child keeps its own copy of the descriptor
        head = subprocess.Popen(
            [sys.executable, "-m", "ray.scripts.scripts", "start", "--head", "--port", str(port),
             "--node-ip-address", "127.0.0.1", "--num-cpus", "2", "--include-dashboard=false",
             "--disable-usage-stats", "--temp-dir", temp_dir, "--block"],
            stdout=log_file, stderr=subprocess.STDOUT, start_new_session=True, env={**os.environ, **token})
    try:
        deadline = time.monotonic() + 120
        while "Ray runtime started" not in log.read_text():
            assert head.poll() is None and time.monotonic() < deadline, log.read_text()[-3000:]
            time.sleep(0.5)
        # a driver given an explicit address must ask for token authentication
        yield f"127.0.0.1:{port}", {"RAY_AUTH_MODE": "token", "RAY_USAGE_STATS_ENABLED": "0", **token}
    finally:
        head.send_signal(signal.SIGTERM)  # --block: the head kills the Ray processes it started
        try:
            head.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
        shutil.rmtree(temp_dir, ignore_errors=True)


@pytest.mark.ray
def test_ray_sweep_runs_its_jobs_on_the_cluster(ray_head, tmp_path):
    address, driver_env = ray_head
    out = run_cli("hydra/launcher=ray", f"hydra.launcher.ray.init.address={address}", f"runs_dir={tmp_path}",
                  *SWEEP, env=driver_env)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Connected to Ray cluster" in out.stderr and "(_run_job pid=" in out.stdout + out.stderr
    assert_finished(tmp_path)


@pytest.mark.ray
def test_ray_worker_reports_a_missing_expert(ray_head, tmp_path):
    address, driver_env = ray_head
    out = run_cli("hydra/launcher=ray", f"hydra.launcher.ray.init.address={address}", f"runs_dir={tmp_path}",
                  "transfer.source=straight", "transfer.zoo=false", *TINY, *SCENES, "seed=0", env=driver_env,
                  timeout=180)
    assert out.returncode != 0
    assert f"no finished dueling run of task 'straight' under {tmp_path}" in out.stderr


def test_ray_address_that_does_not_answer_fails_in_seconds(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_ray_launcher", reason="needs pip install 'trl-torchrl[ray]'")
    port = free_port()  # closed again: nothing listens there
    t0 = time.monotonic()
    out = run_cli("hydra/launcher=ray", f"hydra.launcher.ray.init.address=127.0.0.1:{port}", f"runs_dir={tmp_path}",
                  *SWEEP, timeout=120)
    assert time.monotonic() - t0 < 90  # Ray alone retries such an address for many minutes (90: a busy machine)
    assert out.returncode == 2, out.stderr[-3000:]
    assert out.stderr.strip().splitlines()[-1].startswith(f"error: no Ray cluster answers at 127.0.0.1:{port}")
    assert not list(tmp_path.iterdir())


# -- submitit -----------------------------------------------------------------------------------------------------
def test_submitit_local_sweep(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="needs pip install 'trl-torchrl[slurm]'")
    out = run_cli("hydra/launcher=submitit_local", f"runs_dir={tmp_path}", *SWEEP)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Submitit 'local' sweep output dir" in out.stdout + out.stderr
    assert_finished(tmp_path)
    assert len(list((tmp_path / ".submitit").glob("*/*_log.out"))) == 2  # one log per submitit job


def test_slurm_launcher_without_sbatch_is_a_one_line_error(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="needs pip install 'trl-torchrl[slurm]'")
    if shutil.which("sbatch"):
        pytest.skip("this machine has SLURM's sbatch")
    out = run_cli("hydra/launcher=submitit_slurm", f"runs_dir={tmp_path}", *SWEEP, timeout=120)
    assert out.returncode == 2, out.stderr[-3000:]
    assert out.stderr.strip().startswith("error: hydra/launcher=submitit_slurm submits with SLURM's sbatch")
    assert not list(tmp_path.iterdir())


# -- a launcher whose extra is not installed ----------------------------------------------------------------------
# Both plugins are installed where CI runs this; `None` in sys.modules is how Python marks a module as absent, so
# the CLI below sees an environment without the plugin (Hydra's plugin scan then warns that it cannot import it).
@pytest.mark.parametrize("launcher,plugin,extra,field", [
    ("ray", "hydra_ray_launcher", "ray", None),
    ("submitit_slurm", "hydra_submitit_launcher", "slurm", None),
    # a setting of the plugin's schema that conf/hydra/launcher/ does not hold: without the plugin, Hydra's struct
    # error would come first, were the extra not checked before Hydra composes
    ("submitit_slurm", "hydra_submitit_launcher", "slurm", "hydra.launcher.qos=high")])
def test_missing_extra_is_a_one_line_error(tmp_path, launcher, plugin, extra, field):
    out = run_cli(f"hydra/launcher={launcher}", *([field] if field else []), f"runs_dir={tmp_path}", *SWEEP,
                  timeout=120, prelude=f"import sys, warnings\nsys.modules['hydra_plugins.{plugin}'] = None\n"
                                       "warnings.filterwarnings('ignore', message='(?s).*Error importing')")
    assert out.returncode == 2, out.stderr[-3000:]
    assert out.stderr.strip() == (f"error: hydra/launcher={launcher} needs its Hydra plugin, which is not installed: "
                                  f"pip install 'trl-torchrl[{extra}]'")
    assert not list(tmp_path.iterdir())


def test_the_sweep_callback_names_a_missing_extra(monkeypatch):
    # where the launcher comes from a config, not the command line, the callback is the check
    monkeypatch.setitem(sys.modules, "hydra_plugins.hydra_ray_launcher", None)
    config = OmegaConf.create({"hydra": {"launcher": {"_target_": "hydra_plugins.hydra_ray_launcher.ray_launcher."
                                                                  "RayLauncher"},
                                         "runtime": {"choices": {"hydra/launcher": "ray"}}}})
    with pytest.raises(LauncherError, match=r"^hydra/launcher=ray needs its Hydra plugin, which is not installed: "
                                            r"pip install 'trl-torchrl\[ray\]'$"):
        check_launcher(config)
    # a single run never uses the launcher: the command-line check leaves it to compose
    assert requested_extra_error(["hydra/launcher=ray", "seed=0"], REPO / "conf") is None
    assert requested_extra_error(["-m", "hydra/launcher=ray"], REPO / "conf").startswith("hydra/launcher=ray needs")


def test_launcher_configs_ship_in_the_wheel():
    patterns = read_configuration(REPO / "pyproject.toml", expand=False)["tool"]["setuptools"]["package-data"]
    conf = REPO / "conf"
    shipped = {p for pattern in patterns["trl_torchrl.conf"] for p in glob.glob(pattern, root_dir=conf)}
    assert {"hydra/launcher/ray.yaml", "hydra/launcher/submitit_slurm.yaml", "hydra/launcher/submitit_local.yaml"} \
        <= shipped
    assert shipped == {str(p.relative_to(conf)) for p in conf.rglob("*.yaml")}
