"""The README's first command: `sitl demo` flies its MAVSDK survey and prints a sound summary."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.sitl.procs import spawn

pytestmark = pytest.mark.sitl


def _figure(text: str, label: str) -> float:
    m = re.search(rf"^\[out\]\s+{label}\s+([0-9.]+) m", text, re.MULTILINE)
    assert m is not None, f"no '{label}' line in the summary:\n{text}"
    return float(m.group(1))


def test_demo_flies_the_survey_and_lands_home(tmp_path: Path) -> None:
    demo = spawn(["-m", "sitl.cli", "demo", "--log-dir", str(tmp_path)], "sitl demo")
    try:
        assert demo.exit_code(300.0) == 0, demo.text()
    finally:
        demo.kill()
    text = demo.text()
    assert "waypoint 5/5 reached" in text
    assert "landed and disarmed" in text
    assert _figure(text, "distance flown") > 150.0  # five legs of the survey, out and back
    assert _figure(text, "max tracking error") < 1.0
    assert _figure(text, "landing error") < 1.0
    assert sorted(p.name for p in tmp_path.glob("*.tlog")) == ["api.tlog", "gcs.tlog"]
    assert f"flight plot           {tmp_path / 'flight.png'}" in text
    assert (tmp_path / "flight.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
