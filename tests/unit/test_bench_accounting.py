"""The per-process CPU accounting of tools/bench_telemetry.py (``cpu_delta_s``) on hand-made tables."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

_PATH = Path(__file__).resolve().parents[2] / "tools" / "benchlib.py"


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("benchlib", _PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["benchlib"] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


def test_a_child_reaped_in_the_window_counts_only_after_t0(bench: ModuleType) -> None:
    P = bench.ProcSample
    t0 = {10: P(1, 100, 5.0, 0.0), 11: P(10, 200, 2.0, 0.0)}
    # the child used 3 s more, ended, and its parent reaped its 5 s lifetime; the parent used 1 s more
    t1 = {10: P(1, 100, 6.0, 5.0)}
    assert bench.cpu_delta_s(t0, t1, {10}) == pytest.approx(1.0 + 3.0)


def test_a_parent_that_never_collects_its_childrens_time_is_not_taken_below_its_own(
    bench: ModuleType,
) -> None:
    P = bench.ProcSample
    # SIGCHLD ignored: the child ended, but the parent's reaped time did not grow
    t0 = {10: P(1, 100, 5.0, 0.0), 11: P(10, 200, 2.0, 0.0)}
    t1 = {10: P(1, 100, 5.5, 0.0)}
    assert bench.cpu_delta_s(t0, t1, {10}) == pytest.approx(0.5)


def test_a_reused_pid_counts_from_zero(bench: ModuleType) -> None:
    P = bench.ProcSample
    t0 = {10: P(1, 100, 5.0, 0.0), 12: P(10, 300, 4.0, 0.0)}
    t1 = {10: P(1, 100, 5.0, 4.5), 12: P(10, 400, 0.25, 0.0)}  # pid 12 ended (4.5 s) and came back
    assert bench.cpu_delta_s(t0, t1, {10, 12}) == pytest.approx(0.5 + 0.25)
