"""Campaign reports (sitl.campaign_report): JSON lines, JUnit XML that CI systems read, the table."""

from __future__ import annotations

import io
import json
import xml.etree.ElementTree as ET
from pathlib import Path

from sitl.campaign_report import CaseResult, json_line, junit_xml, summary_table
from sitl.metrics import FlightMetrics

M = FlightMetrics(
    duration_s=30.0, tracking_rmse_m=0.123, max_tilt_deg=12.5, landing_distance_m=0.4, final_alt_m=0.0
)
SRC = Path("/c/circle.toml")


def _results() -> list[CaseResult]:
    return [
        CaseResult(SRC, "circle", "seed=1", (), None, M, 2.5, 30.0, Path("/logs/0")),
        CaseResult(SRC, "circle", "seed=2", ("tilt 40.0° > 35°", "landed 5.00 m from home > 2 m"), None, M,
                   2.4, 30.0, Path("/logs/1")),
        CaseResult(SRC, "circle", "seed=3", (), "plant did not start: port in use\nmore", None, 0.5, 0.0,
                   None),
    ]  # fmt: skip


def test_json_lines_round_trip() -> None:
    lines = [json.loads(json_line(r)) for r in _results()]
    assert [line["passed"] for line in lines] == [True, False, False]
    assert lines[0]["metrics"]["tracking_rmse_m"] == 0.123 and lines[2]["metrics"] is None
    assert lines[1]["failures"] == ["tilt 40.0° > 35°", "landed 5.00 m from home > 2 m"]
    assert lines[2]["error"].startswith("plant did not start") and lines[2]["log_dir"] is None
    assert all("\n" not in json_line(r) for r in _results())


def test_junit_xml_counts_failures_and_errors() -> None:
    root = ET.fromstring(junit_xml(_results(), suite="nightly"))
    assert (root.tag, root.get("name"), root.get("tests"), root.get("failures"), root.get("errors")) == (
        "testsuite", "nightly", "3", "1", "1")  # fmt: skip
    cases = root.findall("testcase")
    assert [c.get("name") for c in cases] == ["circle [seed=1]", "circle [seed=2]", "circle [seed=3]"]
    assert {c.get("classname") for c in cases} == {"circle"}
    assert cases[0].find("failure") is None and cases[0].find("error") is None
    failure = cases[1].find("failure")
    assert failure is not None and failure.get("message") == "tilt 40.0° > 35°; landed 5.00 m from home > 2 m"
    error = cases[2].find("error")
    assert error is not None and error.get("message") == "plant did not start: port in use"
    assert cases[1].findtext("system-out") == "logs: /logs/1"
    assert float(root.get("time", "0")) == 5.4


def test_summary_table() -> None:
    out = io.StringIO()
    summary_table(_results(), out)
    text = out.getvalue()
    assert "circle [seed=1]  PASS      0.123   12.5   0.40    30.0     2.5" in text
    assert "FAIL" in text and "- tilt 40.0° > 35°" in text and "ERROR" in text
    assert "- plant did not start: port in use" in text and "more" not in text
    assert text.endswith("1 of 3 cases passed\n")
