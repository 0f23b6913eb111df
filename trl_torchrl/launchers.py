"""Checks a multirun's launcher before Hydra hands it the jobs (registered as a Hydra callback in conf/config.yaml).

The launcher configs in conf/hydra/launcher/ compose without their plugin installed, so that this check, not a
Hydra stack trace, tells the user which extra to install. A Ray address that does not answer is caught here too
(Ray itself keeps retrying a dead address rather than failing), and a SLURM launcher on a machine without sbatch.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import socket
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from trl_torchrl.errors import fail

# launcher plugin package -> the extra that installs it
EXTRAS = {"hydra_plugins.hydra_ray_launcher": "ray", "hydra_plugins.hydra_submitit_launcher": "slurm"}
RAY_CONNECT_TIMEOUT_S = 5.0


class LauncherError(RuntimeError):
    """A launcher that cannot run the sweep, in one line naming the fix."""


def missing_extra(target: str, name: str) -> str | None:
    """The error for a launcher `_target_` (chosen as hydra/launcher=`name`) whose plugin is not importable."""
    for package, extra in EXTRAS.items():
        if target.startswith(package + ".") and importlib.util.find_spec(package) is None:
            return (f"hydra/launcher={name} needs its Hydra plugin, which is not installed: "
                    f"pip install 'trl-torchrl[{extra}]'")
    return None


def requested_extra_error(argv: list[str], config_dir: str | Path) -> str | None:
    """The missing-extra error of a `hydra/launcher=<name>` on the command line, read before Hydra composes: without
    the plugin its schema is absent too, so an override of one of its fields (hydra.launcher.qos=...) would stop
    composition with Hydra's struct error before the callback below could name the extra. Only for a multirun: a
    single run never uses the launcher."""
    if not {"-m", "--multirun", "hydra.mode=MULTIRUN"} & set(argv):
        return None
    for arg in argv:
        key, _, name = arg.partition("=")
        path = Path(config_dir) / "hydra" / "launcher" / f"{name}.yaml"
        if key.lstrip("+") == "hydra/launcher" and path.is_file():
            return missing_extra(str(OmegaConf.load(path).get("_target_", "")), name)
    return None


def ray_address(launcher: DictConfig) -> str | None:
    """host:port of the Ray cluster the launcher will connect to, or None when it starts a local Ray."""
    init = launcher.get("ray", {}).get("init", {}) or {}
    address = init.get("address") or os.environ.get("RAY_ADDRESS")
    if not address or address in ("auto", "local"):
        return None
    return str(address).removeprefix("ray://")


def check_ray_address(address: str, timeout: float = RAY_CONNECT_TIMEOUT_S) -> None:
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise LauncherError(f"hydra.launcher.ray.init.address={address!r} is not host:port")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as err:
        raise LauncherError(
            f"no Ray cluster answers at {address} ({err.strerror or err}; hydra.launcher.ray.init.address or "
            f"RAY_ADDRESS): start its head with `ray start --head --port {port}`, or leave the address unset "
            "for a local Ray") from None


def check_launcher(config: DictConfig) -> None:
    launcher = config.hydra.launcher
    target = str(launcher.get("_target_", ""))
    error = missing_extra(target, config.hydra.runtime.choices.get("hydra/launcher", target))
    if error:
        raise LauncherError(error)
    if target.endswith(".SlurmLauncher") and shutil.which("sbatch") is None:
        # submitit would fail on the first job with a stack trace from its subprocess call.
        raise LauncherError("hydra/launcher=submitit_slurm submits with SLURM's sbatch, which is not on PATH: run the "
                            "sweep from a cluster's login node, or use hydra/launcher=submitit_local on this machine")
    if target.startswith("hydra_plugins.hydra_ray_launcher."):
        address = ray_address(launcher)
        if address is not None:
            check_ray_address(address)


class LauncherCheck(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        try:
            check_launcher(config)
        except LauncherError as err:
            fail(str(err))  # as train.main's own configuration errors
