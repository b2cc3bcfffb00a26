"""tools/bench_rotorpy.py --quick, as CI runs it: the comparison table against RotorPy, side by side in
one run; the same geometric law with the same gains tracks the circle as RotorPy's SE3 does."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from tests.sitl.procs import REPO

pytestmark = pytest.mark.slow

PLANTS = ("our plant", "RotorPy plant")
CONTROLLERS = ("our cascade", "our geometric law", "geometric, SE3 gains", "RotorPy SE3")


def test_the_rotorpy_comparison_runs_and_prints_every_row() -> None:
    proc = subprocess.run(
        [sys.executable, "tools/bench_rotorpy.py", "--quick"],
        capture_output=True, text=True, timeout=900, cwd=REPO, check=False,
    )  # fmt: skip
    print(proc.stdout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = {}
    for plant in PLANTS:
        for ctl in CONTROLLERS:
            m = re.search(
                rf"^  {re.escape(plant)} +{re.escape(ctl)} +rise +([\d.]+) s +overshoot +([\d.]+) % +"
                rf"settle +([\d.]+) s +([\d.]+) m$", proc.stdout, re.M,
            )  # fmt: skip
            assert m is not None, (plant, ctl, proc.stdout)
            rows[plant, ctl] = tuple(float(v) for v in m.groups())
    for (plant, ctl), (rise, overshoot, settle, rmse) in rows.items():
        assert 0.1 < rise < 6.0 and overshoot < 25.0 and settle < 8.0, (
            plant,
            ctl,
        )  # every pair flew the step
        assert 0.0 < rmse < 0.5, (plant, ctl, rmse)  # and the circle
    # Lee et al.'s law twice, with the same gains: the same tracking on both plants to within 5 %
    # (the strict "no worse than" is printed as met or NOT met, and reported from a full run)
    for plant in PLANTS:
        ours, se3 = rows[plant, "geometric, SE3 gains"][3], rows[plant, "RotorPy SE3"][3]
        assert abs(ours - se3) <= 0.05 * se3, (plant, ours, se3)
    assert re.search(r"^target: geometric, SE3 gains circle RMSE [\d.]+ m <= RotorPy SE3's [\d.]+ m on our "
                     r"plant: (met|NOT met)$", proc.stdout, re.M)  # fmt: skip
    for label in ("RotorPy loop, SE3, 100 Hz", "RotorPy loop, SE3, 250 Hz"):
        m = re.search(rf"{re.escape(label)} +([\d.]+)", proc.stdout)
        assert m is not None and float(m.group(1)) > 0.0, label
    for label in ("in process", "UDP"):
        m = re.search(rf"sitl campaign, {label} +([\d.]+) +([\d.]+)x RotorPy 100 Hz", proc.stdout)
        assert m is not None and float(m.group(1)) > 0.0, label
