"""``sitl campaign FILE...``: every case of the scenario files, on a local process pool.

Each case flies in lockstep at full speed with the real processes over UDP (:func:`sitl.campaign.run_case`),
``--jobs`` at a time (default: the CPUs this process may use, one case per CPU: a lockstep pair keeps
about one CPU busy). It writes ``results.jsonl`` (a line per case, as each ends), ``junit.xml`` and
the summary table into ``--out``, prints a line per case as it ends (and the table at the end), and
exits 1 when any case failed its criteria or could not fly, 2 for bad files or options.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import os
import sys
import time
from pathlib import Path

from sitl.campaign import run_case
from sitl.campaign_report import CaseResult, json_line, junit_xml, summary_table
from sitl.scenario import Scenario, ScenarioError, load


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """Options of ``sitl campaign``."""
    ap.add_argument("files", nargs="+", type=Path, metavar="FILE", help="scenario files (TOML)")
    ap.add_argument("--jobs", type=int, help="cases at once (default: the CPUs available)")
    ap.add_argument(
        "--out", type=Path, help="folder for results, JUnit XML and logs (default logs/campaign-<pid>)"
    )


def run_campaign(args: argparse.Namespace) -> int:
    """Run the campaign ``args`` describe; the exit status."""
    try:
        cases = [case for path in args.files for case in load(path)]
    except ScenarioError as exc:
        print(f"sitl campaign: error: {exc}", file=sys.stderr)
        return 2
    jobs = args.jobs if args.jobs is not None else len(os.sched_getaffinity(0))
    if jobs < 1:
        print("sitl campaign: error: --jobs must be >= 1", file=sys.stderr)
        return 2
    out: Path = args.out if args.out is not None else Path("logs") / f"campaign-{os.getpid()}"
    out.mkdir(parents=True, exist_ok=True)
    print(
        f"campaign: {len(cases)} cases from {len(args.files)} files, {jobs} at a time, in {out}", flush=True
    )
    started = time.monotonic()
    results = _run_all(cases, out, jobs)
    wall_s = time.monotonic() - started
    (out / "junit.xml").write_text(junit_xml(results), encoding="utf-8")
    with (out / "summary.txt").open("w", encoding="utf-8") as f:
        summary_table(results, f)
    summary_table(results, sys.stdout)
    sim_s = sum(r.sim_s for r in results)
    rate = sim_s / wall_s if wall_s > 0 else 0.0
    print(f"{sim_s:.0f} simulated s in {wall_s:.1f} wall s: {rate:.1f} sim s per wall s, {jobs} jobs")
    return 0 if all(r.passed for r in results) else 1


def _run_all(cases: list[Scenario], out: Path, jobs: int) -> list[CaseResult]:
    results: list[CaseResult | None] = [None] * len(cases)
    with (
        (out / "results.jsonl").open("w", encoding="utf-8") as jsonl,
        concurrent.futures.ProcessPoolExecutor(max_workers=jobs) as pool,
    ):
        futures = {pool.submit(run_case, case, out / f"case-{i:04d}"): i for i, case in enumerate(cases)}
        for done, future in enumerate(concurrent.futures.as_completed(futures), 1):
            i = futures[future]
            result = future.result()  # run_case returns every failure as a result
            results[i] = result
            jsonl.write(json_line(result) + "\n")
            jsonl.flush()
            verdict = "PASS" if result.passed else ("ERROR" if result.error else "FAIL")
            print(f"[{done}/{len(cases)}] {verdict} {result.title} ({result.wall_s:.1f} s)", flush=True)
    return [r for r in results if r is not None]
