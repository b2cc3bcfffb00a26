"""The tables and the JSON of ``tools/bench_sitl.py``: one tree with its targets, or two side by side."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

from bench_sitl_run import Marginal, RunResult, Setup
from benchlib import Column, Tree, print_side_by_side, ratio, tree_legend

TARGET_LOCKSTEP_X = 25.0  # simulated seconds per wall second
TARGET_P99_US_250 = 300.0  # tick lateness p99 at 250 Hz in real time

Floor = tuple[dict[str, Any], float, int]  # timer floor: loop health, CPU, final margin


def _cpus(r: RunResult) -> str:
    """The two CPU columns (plant, autopilot); ``*`` marks a whole-life figure."""
    plant = f"{r.cpu_plant:.2f}{'*' if r.cpu_plant_whole_life else ' '}"
    ap = f"{r.cpu_autopilot:.2f}{'*' if r.cpu_autopilot_whole_life else ' '}"
    return f"{plant:>10s} {ap:>8s}"


def per_step_us(r: RunResult) -> dict[str, float]:
    """Wall and CPU µs per control tick of a lockstep run (one tick = one plant step)."""
    ticks = max(1, int(r.loop_health["ticks"]))
    wall = r.wall_s / ticks * 1e6
    plant, ap = r.cpu_plant * wall, r.cpu_autopilot * wall
    return {"wall": wall, "plant_cpu": plant, "autopilot_cpu": ap}


def _lockstep_title(short_s: float, long_s: float) -> None:
    print()
    print(
        "lockstep closed loop: plant speed factor 0, autopilot lockstep 250 Hz, estimator, noise, flight log"
    )
    print(f"(marginal speed = Δsim / Δwall between the {short_s:g} s and {long_s:g} s runs of each setup)")


def _floor_line(floor: Floor) -> str:
    fh, floor_cpu, floor_margin = floor
    return (
        f"{'timer floor: clock only, no work, 250 Hz':38s} {fh['ticks']:6d} {fh['late_p50_us']:7.0f} "
        f"{fh['late_p99_us']:7.0f} {fh['late_max_us']:8.0f} {fh['overruns']:8d} {fh['stalls']:6d} "
        f"{'':>10s} {floor_cpu:8.2f} {floor_margin:7d}"
    )


def _footer(runs: Sequence[RunResult]) -> None:
    print("margin = how early the loop woke before a tick at the end of the run [µs] (autopilot.clock)")
    if any(r.cpu_autopilot_whole_life or r.cpu_plant_whole_life for r in runs):
        print("* process gone before its exit line was read: whole-life CPU (incl. start-up) shown")
    print("CPU = (user + sys CPU s) / wall s over the autopilot's start→exit window; 1.00 = one core")
    print(
        "steal = CPU the hypervisor gave to other guests while this one wanted to run, in cores "
        "(/proc/stat, over the whole run); above 0.05 the figures measure the host as much as this code"
    )
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


def print_report(
    setups: dict[str, Setup],
    by_setup: dict[str, Marginal],
    rt: Sequence[tuple[Setup, RunResult]],
    floor: Floor,
    rt_s: float,
) -> None:
    """One tree: each lockstep setup's marginal speed, each real-time row, the targets."""
    chosen = list(by_setup)
    head_name = chosen[0]
    head = by_setup[head_name]
    _lockstep_title(head.short.duration_s, head.long.duration_s)
    print(
        f"{'setup':52s} {'sim/wall':>9s} {'wall µs/step':>13s} "
        f"{'CPU plant':>10s} {'CPU ap':>8s} {'steal':>6s} {'alt m':>6s}"
    )
    for name in chosen:
        m = by_setup[name]
        mark = "  ← held to the target" if name == head_name else ""
        print(
            f"{setups[name].label:52s} {m.speed_x:8.2f}× {m.step_us:13.0f} {_cpus(m.long)} "
            f"{m.long.steal_cores:6.2f} {m.long.final_alt_m:6.2f}{mark}"
        )
    speed = head.speed_x
    verdict = "meets" if speed >= TARGET_LOCKSTEP_X else "MISSES"
    print(
        f"target ≥ {TARGET_LOCKSTEP_X:g}× ({4000 / TARGET_LOCKSTEP_X:.0f} µs per 4 ms step), "
        f"{setups[head_name].label}: {speed:.2f}×, ratio {speed / TARGET_LOCKSTEP_X:.2f}  {verdict}"
    )
    best = max(chosen, key=lambda name: by_setup[name].speed_x)
    if best != head_name:
        b_speed = by_setup[best].speed_x
        b_verdict = "meets" if b_speed >= TARGET_LOCKSTEP_X else "MISSES"
        print(
            f"fastest setup, {setups[best].label}: {b_speed:.2f}×, "
            f"ratio {b_speed / TARGET_LOCKSTEP_X:.2f}  {b_verdict}"
        )
    per_step = per_step_us(head.long)
    print(
        f"per 4 ms step ({setups[head_name].label}, {head.long.duration_s:g} s run): "
        f"wall {per_step['wall']:.0f} µs, CPU plant {per_step['plant_cpu']:.0f} "
        f"+ autopilot {per_step['autopilot_cpu']:.0f} µs"
    )
    print()
    print(f"real time: plant speed factor 1, autopilot wall clock (timerfd), hover {rt_s:g} s")
    print(
        f"{'case':38s} {'ticks':>6s} {'p50 µs':>7s} {'p99 µs':>7s} {'max µs':>8s} {'overruns':>8s} "
        f"{'stalls':>6s} {'CPU plant':>10s} {'CPU ap':>8s} {'margin':>7s} {'steal':>6s} {'alt m':>6s}  target"
    )
    for case, r in rt:
        h = r.loop_health
        margin = "?" if r.spin_margin_us is None else f"{r.spin_margin_us}"
        line = (
            f"{case.label:38s} {h['ticks']:6d} {h['late_p50_us']:7.0f} {h['late_p99_us']:7.0f} "
            f"{h['late_max_us']:8.0f} {h['overruns']:8d} {h['stalls']:6d} "
            f"{_cpus(r)} {margin:>7s} {r.steal_cores:6.2f} "
            f"{r.final_alt_m:6.2f}"
        )
        if r.rate_hz == 250:
            ok = "meets" if h["late_p99_us"] <= TARGET_P99_US_250 else "MISSES"
            line += (
                f"  p99 ≤ {TARGET_P99_US_250:g} µs, ratio {h['late_p99_us'] / TARGET_P99_US_250:.2f}  {ok}"
            )
        print(line)
    print(_floor_line(floor))
    _footer([*(m for m in (head.short, head.long)), *(r for _, r in rt)])


def report_json(
    setups: dict[str, Setup],
    by_setup: dict[str, Marginal],
    rt: Sequence[tuple[Setup, RunResult]],
    floor: Floor,
) -> dict[str, Any]:
    """The JSON of one tree (``print_report``'s figures and every run)."""
    head_name = next(iter(by_setup))
    head = by_setup[head_name]
    return {
        "lockstep": {
            "setup": head_name,
            "setups": {
                name: {
                    "label": setups[name].label,
                    "runs": [m.short.as_json(), m.long.as_json()],
                    "marginal_speed_x": m.speed_x,
                }
                for name, m in by_setup.items()
            },
            "runs": [head.short.as_json(), head.long.as_json()],
            "marginal_sim_s": head.d_sim_s,
            "marginal_wall_s": head.d_wall_s,
            "speed_x": head.speed_x,
            "target_x": TARGET_LOCKSTEP_X,
            "ratio": head.speed_x / TARGET_LOCKSTEP_X,
            "meets_target": head.speed_x >= TARGET_LOCKSTEP_X,
            "per_step_us_long_run": per_step_us(head.long),
        },
        "timer_floor_250hz": {"loop_health": floor[0], "cpu": floor[1], "margin_us": floor[2]},
        "realtime": {
            case.label: r.as_json()
            | (
                {
                    "target_p99_us": TARGET_P99_US_250,
                    "ratio": r.loop_health["late_p99_us"] / TARGET_P99_US_250,
                    "meets_target": r.loop_health["late_p99_us"] <= TARGET_P99_US_250,
                }
                if r.rate_hz == 250
                else {}
            )
            for case, r in rt
        },
    }


# --- two trees --------------------------------------------------------------------------------------

Pairs = dict[str, list[Any]]  # "new"/"old" → one result per pair


def _late(key: str) -> Any:
    return lambda r: float(r.loop_health[key])


def print_comparison(
    tree_list: Sequence[Tree],
    setups: dict[str, Setup],
    lockstep: dict[str, Pairs],
    rt: Sequence[tuple[Setup, Pairs]],
    floor: Floor,
    short_s: float,
    long_s: float,
    rt_s: float,
) -> None:
    """Two trees measured alternately: per row and pair, new beside old and their ratio."""
    print()
    print(tree_legend(tree_list))
    _lockstep_title(short_s, long_s)
    print_side_by_side(
        44,
        [(setups[name].label, pairs) for name, pairs in lockstep.items()],
        Column("sim/wall", 6, ".2f", lambda m: m.speed_x),
        [
            Column("µs/step", 5, ".0f", lambda m: m.step_us),
            Column("CPU ap", 5, ".2f", lambda m: m.long.cpu_autopilot),
            Column("CPU plant", 5, ".2f", lambda m: m.long.cpu_plant),
            Column("steal short", 5, ".2f", lambda m: m.short.steal_cores),
            Column("steal long", 5, ".2f", lambda m: m.long.steal_cores),
        ],
    )
    print("new/old > 1: the new tree steps faster")
    print()
    print(f"real time: plant speed factor 1, autopilot wall clock (timerfd), hover {rt_s:g} s")
    print_side_by_side(
        38,
        [(case.label, pairs) for case, pairs in rt],
        Column("p99 µs", 6, ".0f", _late("late_p99_us")),
        [
            Column("p50 µs", 5, ".0f", _late("late_p50_us")),
            Column("max µs", 6, ".0f", _late("late_max_us")),
            Column("CPU ap", 5, ".2f", lambda r: r.cpu_autopilot),
            Column("steal", 5, ".2f", lambda r: r.steal_cores),
        ],
    )
    print("new/old < 1: the new tree's loop is less late")
    fh, floor_cpu, floor_margin = floor
    print(
        f"timer floor (this process, clock only, no work, 250 Hz): p50 {fh['late_p50_us']:.0f} µs, "
        f"p99 {fh['late_p99_us']:.0f} µs, max {fh['late_max_us']:.0f} µs, CPU {floor_cpu:.2f}, "
        f"margin {floor_margin} µs"
    )
    runs = [r for pairs in lockstep.values() for ms in pairs.values() for m in ms for r in (m.short, m.long)]
    runs += [r for _, pairs in rt for rs in pairs.values() for r in rs]
    _footer(runs)


def comparison_json(
    tree_list: Sequence[Tree],
    setups: dict[str, Setup],
    lockstep: dict[str, Pairs],
    rt: Sequence[tuple[Setup, Pairs]],
    floor: Floor,
) -> dict[str, Any]:
    """The JSON of two trees: every run of every pair, with the ratios new/old."""

    def marginal(m: Marginal) -> dict[str, Any]:
        return {"runs": [m.short.as_json(), m.long.as_json()], "marginal_speed_x": m.speed_x}

    return {
        "trees": {t.label: {"desc": t.desc, "path": str(t.path)} for t in tree_list},
        "lockstep": {
            name: {
                "label": setups[name].label,
                "pairs": [
                    {"new": marginal(n), "old": marginal(o), "ratio_speed": ratio(n.speed_x, o.speed_x)}
                    for n, o in zip(pairs["new"], pairs["old"], strict=True)
                ],
            }
            for name, pairs in lockstep.items()
        },
        "realtime": {
            case.label: {
                "pairs": [
                    {
                        "new": n.as_json(),
                        "old": o.as_json(),
                        "ratio_p99": ratio(n.loop_health["late_p99_us"], o.loop_health["late_p99_us"]),
                    }
                    for n, o in zip(pairs["new"], pairs["old"], strict=True)
                ]
            }
            for case, pairs in rt
        },
        "timer_floor_250hz": {"loop_health": floor[0], "cpu": floor[1], "margin_us": floor[2]},
    }
