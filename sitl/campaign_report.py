"""What a campaign writes about its cases: one JSON line per case, JUnit XML for CI systems, a summary.

Pure functions over :class:`CaseResult`; the runner fills them in. JUnit: one ``<testsuite>`` per
campaign, one ``<testcase>`` per case (``classname`` the scenario file's stem, ``name`` the scenario and
its sweep values), ``<failure>`` with every criterion missed, ``<error>`` when the case could not fly
(a process that did not start, a timeout), ``time`` in wall seconds; the log folder goes to
``<system-out>`` so a CI page links a failure to its logs.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TextIO

from sitl.metrics import FlightMetrics


@dataclass(frozen=True, slots=True)
class CaseResult:
    """One case's outcome.

    Attributes:
        source: the scenario file.
        name: the scenario's name.
        case: its sweep values ("" without a sweep).
        failures: the criteria it missed (empty and ``error`` None: passed).
        error: why it could not be flown at all (None: it flew).
        metrics: what it measured (None when it did not fly).
        wall_s: wall seconds the case took.
        sim_s: simulated seconds flown.
        log_dir: its logs.
    """

    source: Path
    name: str
    case: str
    failures: tuple[str, ...]
    error: str | None
    metrics: FlightMetrics | None
    wall_s: float
    sim_s: float
    log_dir: Path | None

    @property
    def passed(self) -> bool:
        """Flew and met every criterion."""
        return self.error is None and not self.failures

    @property
    def title(self) -> str:
        """Scenario name and sweep values."""
        return f"{self.name} [{self.case}]" if self.case else self.name


def json_line(result: CaseResult) -> str:
    """One JSON object on one line (no newline)."""
    record = {
        "source": str(result.source),
        "name": result.name,
        "case": result.case,
        "passed": result.passed,
        "failures": list(result.failures),
        "error": result.error,
        "metrics": asdict(result.metrics) if result.metrics is not None else None,
        "wall_s": round(result.wall_s, 3),
        "sim_s": round(result.sim_s, 3),
        "log_dir": str(result.log_dir) if result.log_dir is not None else None,
    }
    return json.dumps(record, sort_keys=True, allow_nan=False)


def junit_xml(results: Sequence[CaseResult], suite: str = "sitl campaign") -> str:
    """The JUnit XML document of ``results``."""
    failures = sum(1 for r in results if r.error is None and r.failures)
    errors = sum(1 for r in results if r.error is not None)
    root = ET.Element(
        "testsuite",
        name=suite,
        tests=str(len(results)),
        failures=str(failures),
        errors=str(errors),
        time=f"{sum(r.wall_s for r in results):.3f}",
    )
    for r in results:
        case = ET.SubElement(root, "testcase", classname=r.source.stem, name=r.title, time=f"{r.wall_s:.3f}")
        if r.error is not None:
            ET.SubElement(
                case, "error", message=r.error.splitlines()[0] if r.error else "error"
            ).text = r.error
        elif r.failures:
            ET.SubElement(case, "failure", message="; ".join(r.failures)).text = "\n".join(r.failures)
        if r.log_dir is not None:
            ET.SubElement(case, "system-out").text = f"logs: {r.log_dir}"
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def summary_table(results: Sequence[CaseResult], out: TextIO) -> None:
    """A plain-text table of every case and the totals, for a terminal or a CI log."""
    width = max([len(r.title) for r in results] + [4])
    out.write(
        f"{'case':<{width}}  result  {'rmse m':>7} {'tilt °':>6} {'land m':>6} {'sim s':>7} {'wall s':>7}\n"
    )
    for r in results:
        m = r.metrics
        verdict = "PASS" if r.passed else ("ERROR" if r.error is not None else "FAIL")
        rmse = f"{m.tracking_rmse_m:7.3f}" if m is not None and m.tracking_rmse_m is not None else f"{'-':>7}"
        tilt = f"{m.max_tilt_deg:6.1f}" if m is not None else f"{'-':>6}"
        land = f"{m.landing_distance_m:6.2f}" if m is not None else f"{'-':>6}"
        out.write(f"{r.title:<{width}}  {verdict:<6}  {rmse} {tilt} {land} {r.sim_s:7.1f} {r.wall_s:7.1f}\n")
        for why in r.failures or ((r.error.splitlines()[0],) if r.error else ()):
            out.write(f"{'':<{width}}    - {why}\n")
    passed = sum(r.passed for r in results)
    out.write(f"{passed} of {len(results)} cases passed\n")
