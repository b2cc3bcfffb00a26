"""Fixtures shared by the process-starting tests."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from tests.sitl.procs import REPO


@pytest.fixture(scope="session")
def mavsdk3_python() -> Path:
    """The MAVSDK 3.x venv's python, made (once, then cached) by the project's own script."""
    done = subprocess.run(
        ["bash", str(REPO / "tools" / "bootstrap_mavsdk3.sh")],
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    return Path(done.stdout.strip().splitlines()[-1])
