"""The code (notebooks included) passes `ruff check` under the rules pinned in pyproject.toml's [tool.ruff.lint]."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_ruff_check_passes():
    pytest.importorskip("ruff")
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "trl_torchrl", "tests", "benchmarks", "examples",
                          "notebooks"], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
