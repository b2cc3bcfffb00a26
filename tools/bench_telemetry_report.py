"""The tables and the JSON of ``tools/bench_telemetry.py``: one tree with its target, or two side by side."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

from bench_telemetry_run import CASE_TITLES, RATE_HZ, CaseResult
from benchlib import Column, Tree, print_side_by_side, ratio, tree_legend

TARGET_P99_US = 500.0  # tick lateness p99 of the 250 Hz loop in real time, with telemetry load
OTHERS_WARN_CORES = 0.25  # foreign CPU load in a window above which the figures are flagged
STEAL_WARN_CORES = 0.05  # hypervisor steal in a window above which the figures are flagged


def _verdict(p99: float) -> str:
    ok = "meets" if p99 <= TARGET_P99_US else "MISSES"
    return f"p99 ≤ {TARGET_P99_US:g} µs, ratio {p99 / TARGET_P99_US:.2f}  {ok}"


def _cpu_cell(r: CaseResult, name: str) -> str:
    return f"{r.cpu[name]:.2f}" if name in r.cpu else "-"


def print_report(results: Sequence[CaseResult], duration_s: float) -> None:
    """The table, one row per case, target next to the p99 figure."""
    print()
    print(
        f"real time: plant speed factor 1, autopilot wall clock {RATE_HZ} Hz, hover at 5 m, all default "
        f"streams on both links; window = the control loop's life ({duration_s:g} s), clients connected first"
    )
    print(
        f"{'case':21s} {'ticks':>6s} {'p50 µs':>7s} {'p99 µs':>7s} {'max µs':>8s} {'overruns':>8s} "
        f"{'stalls':>6s} {'CPU ap':>6s} {'plant':>6s} {'mavsdk':>6s} {'mavproxy':>8s} {'bench':>6s} "
        f"{'others':>6s} {'steal':>6s} {'alt m':>6s}  target"
    )
    for r in results:
        h = r.loop_health
        print(
            f"{CASE_TITLES[r.case]:21s} {h['ticks']:6d} {h['late_p50_us']:7.0f} {h['late_p99_us']:7.0f} "
            f"{h['late_max_us']:8.0f} {h['overruns']:8d} {h['stalls']:6d} "
            f"{_cpu_cell(r, 'autopilot'):>6s} {_cpu_cell(r, 'plant'):>6s} {_cpu_cell(r, 'mavsdk'):>6s} "
            f"{_cpu_cell(r, 'mavproxy'):>8s} {_cpu_cell(r, 'bench'):>6s} {_cpu_cell(r, 'others'):>6s} "
            f"{_cpu_cell(r, 'steal'):>6s} {r.final_alt_m:6.2f}  "
            f"{_verdict(h['late_p99_us'])}"
        )
    print()
    print("telemetry in the window (datagrams/s at the links' configured outputs; messages/s at MAVSDK):")
    for r in results:
        sinks = ", ".join(f"{k} output {v:.1f}/s" for k, v in r.sink_datagrams_per_s.items())
        line = f"  {CASE_TITLES[r.case]:21s} {sinks}"
        if r.mavsdk_rates_hz:
            line += "; MAVSDK " + ", ".join(f"{k} {v:.1f}/s" for k, v in r.mavsdk_rates_hz.items())
        if r.mavproxy != "-":
            line += f"; GCS client: {r.mavproxy}"
            if r.mavproxy == "MAVProxy":
                line += " (parameters downloaded before the window)" if r.mavproxy_params else ""
        print(line)
    if any(r.mavproxy == "pymavlink stand-in" for r in results):
        print(
            "NOTE: MAVProxy is not importable here; case (c) used a pymavlink udpout stand-in "
            "(1 Hz GCS heartbeat, reads everything) in its place"
        )
    print(
        "CPU = (user + sys CPU s) / wall s from the plant's first step to the autopilot's exit line, "
        "each process with its descendants; 1.00 = one core"
    )
    print(
        f"others = CPU of every other process on the host ({os.cpu_count()} cores, /proc/*/stat) over the "
        "same window: load this benchmark does not control"
    )
    print(
        "steal = CPU the hypervisor gave to other guests while this one wanted to run (/proc/stat), in cores"
    )
    print(
        "lateness = the autopilot's loop_health over its whole control loop, which starts only after the "
        "clients are connected"
    )
    busy = [
        CASE_TITLES[r.case]
        for r in results
        if r.cpu.get("others", 0.0) > OTHERS_WARN_CORES or r.cpu.get("steal", 0.0) > STEAL_WARN_CORES
    ]
    if busy:
        print(
            f"WARNING: other processes used more than {OTHERS_WARN_CORES:g} core, or the host stole more "
            f"than {STEAL_WARN_CORES:g}, during {', '.join(busy)}: "
            "the lateness there measures host contention as much as the autopilot; re-run on a quiet host"
        )
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


def report_json(results: Sequence[CaseResult]) -> dict[str, Any]:
    """The JSON of one tree: every case, with its target."""
    return {
        "rate_hz": RATE_HZ,
        "target_p99_us": TARGET_P99_US,
        "cases": {
            r.case: asdict(r)
            | {
                "ratio": r.loop_health["late_p99_us"] / TARGET_P99_US,
                "meets_target": r.loop_health["late_p99_us"] <= TARGET_P99_US,
            }
            for r in results
        },
    }


# --- two trees --------------------------------------------------------------------------------------

Pairs = dict[str, list[CaseResult]]  # "new"/"old" → one result per pair


def _late(key: str) -> Any:
    return lambda r: float(r.loop_health[key])


def _cpu(name: str) -> Any:
    return lambda r: r.cpu.get(name, float("nan"))


def print_comparison(tree_list: Sequence[Tree], by_case: dict[str, Pairs], duration_s: float) -> None:
    """Two trees measured alternately: per case and pair, new beside old and their p99 ratio."""
    print()
    print(tree_legend(tree_list))
    print(
        f"real time: plant speed factor 1, autopilot wall clock {RATE_HZ} Hz, hover at 5 m, all default "
        f"streams on both links; window = the control loop's life ({duration_s:g} s)"
    )
    print_side_by_side(
        21,
        [(CASE_TITLES[case], pairs) for case, pairs in by_case.items()],
        Column("p99 µs", 6, ".0f", _late("late_p99_us")),
        [
            Column("p50 µs", 5, ".0f", _late("late_p50_us")),
            Column("max µs", 6, ".0f", _late("late_max_us")),
            Column("CPU ap", 5, ".2f", _cpu("autopilot")),
            Column("others", 5, ".2f", _cpu("others")),
            Column("steal", 5, ".2f", _cpu("steal")),
        ],
    )
    print(f"new/old < 1: the new tree's loop is less late; target p99 ≤ {TARGET_P99_US:g} µs")
    print(
        "CPU = (user + sys CPU s) / wall s from the plant's first step to the autopilot's exit line; "
        "others = every other process on the host; steal = hypervisor steal (/proc/stat); in cores"
    )
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


def comparison_json(tree_list: Sequence[Tree], by_case: dict[str, Pairs]) -> dict[str, Any]:
    """The JSON of two trees: every case of every pair, with the p99 ratio new/old."""
    return {
        "rate_hz": RATE_HZ,
        "target_p99_us": TARGET_P99_US,
        "trees": {t.label: {"desc": t.desc, "path": str(t.path)} for t in tree_list},
        "cases": {
            case: {
                "pairs": [
                    {
                        "new": asdict(n),
                        "old": asdict(o),
                        "ratio_p99": ratio(n.loop_health["late_p99_us"], o.loop_health["late_p99_us"]),
                    }
                    for n, o in zip(pairs["new"], pairs["old"], strict=True)
                ]
            }
            for case, pairs in by_case.items()
        },
    }
