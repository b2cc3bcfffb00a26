"""Coverage-guided fuzzing in CI (safety matrix A8): the kept corpus replays clean, and a seeded,
bounded atheris run of each target finds nothing (tools/fuzz_coverage.py; longer runs documented there).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tools.fuzz_coverage import CORPUS, TARGET_NAMES
from tools.fuzz_targets import TARGETS, InvariantError, check_decoded, seed_inputs

REPO = Path(__file__).resolve().parents[2]
CI_RUNS = {"codec": 30_000, "services": 6_000, "simlink": 15_000}  # ~20 s of fuzzing each on 2 vCPUs


@pytest.mark.parametrize("target", TARGET_NAMES)
def test_the_kept_corpus_replays_without_a_finding(target: str) -> None:
    inputs = sorted(p for p in (CORPUS / target).iterdir() if p.is_file())
    names = {p.name for p in inputs}
    assert set(seed_inputs(target)) <= names, "a seed is missing: run tools/fuzz_coverage.py seed"
    assert not [n for n in names if n.startswith(("crash-", "leak-", "timeout-"))], "a finding is kept"
    for path in inputs:
        TARGETS[target](path.read_bytes())  # raises on a finding


def test_the_targets_find_what_they_must() -> None:
    # the invariant checks can fail (the targets are not vacuous): an unsigned command is a finding
    class Unsigned:
        _signed = False

        def get_type(self) -> str:
            return "COMMAND_LONG"

        def get_srcSystem(self) -> int:
            return 255

        def get_srcComponent(self) -> int:
            return 190

        def get_msgId(self) -> int:
            return 76

    with pytest.raises(InvariantError, match="unsigned COMMAND_LONG"):
        check_decoded([Unsigned()], signed_only=True)


@pytest.mark.parametrize("target", TARGET_NAMES)
def test_a_bounded_coverage_guided_run_finds_nothing(target: str) -> None:
    runs = CI_RUNS[target]
    proc = subprocess.run(
        [sys.executable, str(REPO / "tools" / "fuzz_coverage.py"), "fuzz", target, "--runs", str(runs),
         "--seed", "1"],
        capture_output=True, text=True, timeout=600, cwd=REPO, check=False,
    )  # fmt: skip
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-4000:]
    assert f"Done {runs} runs" in log, log[-2000:]
    # instrumented and exercised: the corpus alone reaches a good part of the code under test (a run
    # that instruments nothing reports a handful of edges)
    inited = re.search(r"INITED cov: (\d+)", log)
    cov = [int(m) for m in re.findall(r"cov: (\d+)", log)]
    assert inited is not None and int(inited.group(1)) >= 100, log[-2000:]
    print(f"{target}: {runs} runs, coverage {inited.group(1)} → {cov[-1]} edges")
