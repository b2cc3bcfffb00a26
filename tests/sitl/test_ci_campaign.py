"""The CI campaign: tools/campaigns/ci (19 cases: circles on both airframes, a figure-eight, steps over
a gain sweep, hovers in wind and gusts, missions, a GNSS loss), every case flown in one process on the
flight core and held to its criteria. The same files over UDP are the documented slower command."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from tests.sitl.procs import REPO

pytestmark = pytest.mark.slow


def test_the_ci_campaign_passes_in_process(tmp_path: Path) -> None:
    files = sorted(str(p) for p in (REPO / "tools" / "campaigns" / "ci").glob("*.toml"))
    proc = subprocess.run(
        [sys.executable, "-m", "sitl.cli", "campaign", *files, "--transport", "inprocess",
         "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=600, cwd=REPO, check=False,
    )  # fmt: skip
    print(proc.stdout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    results = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert len(results) == 19 and all(r["passed"] for r in results)
    root = ET.parse(tmp_path / "junit.xml").getroot()
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("19", "0", "0")
    by_name = {(r["name"], r["case"]): r["metrics"] for r in results}
    # what the campaign measured, not only that it passed: the 1 m circle tracks within 0.3 m RMS
    # on both airframes, the vehicle leans into a 4 m/s wind, the missions land at home
    for key in [("circle", f"seed={s}") for s in (1, 2, 3, 4)] + [
        ("circle +", "seed=1"),
        ("circle +", "seed=2"),
    ]:
        assert by_name[key]["tracking_rmse_m"] < 0.3, (key, by_name[key])
    assert by_name[("hover in wind", "wind=4/0/0 gust=0")]["max_tilt_deg"] > 4.0
    assert by_name[("hover in wind", "wind=0/0/0 gust=0")]["max_tilt_deg"] < 3.0
    for seed in ("seed=1", "seed=2"):
        assert by_name[("out and back", seed)]["landing_distance_m"] < 1.5
    assert "19 of 19 cases passed" in proc.stdout
