"""A non-editable install finds its Hydra configs (they ship inside the package)."""

from __future__ import annotations

import os
import site
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

from conftest import REPO


def test_installed_wheel_lists_the_config_groups(tmp_path):
    clean = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # a checkout on it would shadow the wheel
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(tmp_path / "dist")], check=True, capture_output=True)
    wheel = next((tmp_path / "dist").glob("trl_torchrl-*.whl"))
    venv.create(tmp_path / "venv")  # without pip: this interpreter's pip installs into it (--python)
    python = tmp_path / "venv" / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps", str(wheel)],
                   check=True, capture_output=True, env=clean)
    # The dependencies come from this interpreter's site-packages (a venv's or the system's; system_site_packages
    # would see only the base interpreter's). A .pth appends them after the inner venv's own site-packages, so the
    # wheel's copy is found first, and its lines are plain paths: the editable install's finder there never runs.
    # Written after the install, so pip does not see this interpreter's trl-torchrl as one to replace.
    inner = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                           capture_output=True, text=True, check=True).stdout.strip()
    outer = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"], *site.getsitepackages()]
    if site.ENABLE_USER_SITE:
        outer.append(site.getusersitepackages())
    (Path(inner) / "outer-interpreter.pth").write_text("\n".join(dict.fromkeys(outer)) + "\n")
    out = subprocess.run([python, "-m", "trl_torchrl.train", "--help"], capture_output=True, text=True,
                         cwd=tmp_path, check=True, env=clean)
    assert "task: left, right, straight" in out.stdout and "transfer: default" in out.stdout
    assert "experiment: paper_training, paper_transfer, tl_vs_scratch" in out.stdout
    # Every subpackage of the checkout is in the wheel (the package list in pyproject.toml is explicit), and the
    # configs are the packaged copy, not the checkout's conf/.
    init_files = (REPO / "trl_torchrl").glob("**/__init__.py")
    subpackages = sorted(".".join(p.parent.relative_to(REPO).parts) for p in init_files)
    code = (f"import importlib; [importlib.import_module(m) for m in {subpackages}]; "
            "import trl_torchrl.train as t; print(t.CONFIG_PATH)")
    imported = subprocess.run([python, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=False,
                              env=clean)
    assert imported.returncode == 0, imported.stderr[-2000:]
    assert str(tmp_path / "venv") in imported.stdout


def test_git_keeps_the_results_run_summaries():
    """What a study commits under results/<question>/runs/ is not ignored; only the top-level runs/ is scratch (a
    bare `runs/` pattern once kept every study's run summaries out of git)."""
    paths = ["results/paper/runs/x/run.json", "results/ceiling/runs/x/eval.json", "runs/x/run.json"]
    out = subprocess.run(["git", "check-ignore", "--no-index", *paths], cwd=REPO, capture_output=True, text=True)
    assert out.returncode in (0, 1), out.stderr
    assert out.stdout.split() == ["runs/x/run.json"]
