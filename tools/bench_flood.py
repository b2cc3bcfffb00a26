#!/usr/bin/env python3
"""Benchmark of a MAVLink flood against a flying vehicle (matrix A7), with a quiet run side by side.

    python tools/bench_flood.py [--seconds S] [--rate HZ] [--speed-factor F]

Each run starts the real plant and autopilot (real time by default, so lateness is wall-clock
lateness), takes off with the script ``0:0,0,5`` and keeps a ground station's 1 Hz HEARTBEAT on the GCS
link. The flood run then sends, for S seconds each, valid HEARTBEATs from foreign system ids (other
vehicles, type quadrotor) at HZ a second (default 50 000, the matrix's A7 rate; 0: as fast as one
loopback socket goes, about twice that here), and then COMMAND_LONGs (ARM with param1 = 7, which is
refused: an answer and a STATUSTEXT each) at 1000/s; the quiet run sends nothing but the heartbeat.
Printed side by side: the control loop's lateness (p50, p99, max [µs]) and overruns from the
autopilot's summary, the flood rates, the COMMAND_ACKs per command (exactly one is right),
the STATUSTEXTs per second the ground station received during the command flood (the link allows 10/s
after a burst of 100), whether a failsafe acted (it must not) and which, and the autopilot's RSS growth
[MB]. A datagram the kernel drops because the vehicle's socket buffer is full never reaches the
vehicle: the commands the vehicle handled (its summary) are the ones that must get exactly one ACK,
and the rest are printed as UDP losses.

First, side by side: what one datagram costs the ground link [µs], another vehicle's HEARTBEAT (the
flood's; a CRC check, :meth:`MavlinkCodec.foreign_heartbeat`) against a ground station's (decoded and
dispatched).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import socket
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as m2

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from autopilot.mavlink.codec import MavlinkCodec  # noqa: E402
from autopilot.mavlink.link import LinkConfig, MavlinkUdpLink  # noqa: E402
from sitl.supervisor import Child, children, python_command  # noqa: E402


@dataclass
class Outcome:
    """What one run measured."""

    loop: dict[str, float]
    heartbeats_per_s: float
    commands_sent: int
    commands_handled: int
    acks: int
    texts_per_s_max: int
    failsafe: bool
    failsafes: list[str]
    rss_growth_mb: float


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return 0.0


def link_cost_us(mav_type: int, n: int = 100_000, repeats: int = 5) -> float:
    """Best-of-``repeats`` mean cost [µs] of one HEARTBEAT datagram of ``mav_type`` on a ground link."""
    other = MavlinkCodec(42, 1)
    data = other.encode(other.mav.heartbeat_encode(mav_type, m2.MAV_AUTOPILOT_PX4, 0, 0, 4))
    link = MavlinkUdpLink(LinkConfig("gcs", ("127.0.0.1", 0)), MavlinkCodec(1, 1), lambda _m, _a, _l: None)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            link.on_datagram(data, ("127.0.0.1", 14550))
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def one_run(
    work: Path, seconds: float, flood: bool, speed_factor: float, rate_hz: float = 50_000.0
) -> Outcome:
    """A run with (``flood``) or without the flood (foreign HEARTBEATs at ``rate_hz``, 0: unpaced)."""
    with children() as kids:
        plant_cmd = python_command("sitl.cli", "plant", "--port", "0", "--speed-factor", f"{speed_factor:g}")
        plant = Child("plant", plant_cmd, cwd=REPO)
        kids.append(plant)
        _, line = plant.wait_line(r"^plant listening on 127\.0\.0\.1:\d+$", 60.0, stream="out")
        clock = "wall" if speed_factor > 0 else "lockstep"
        ap_cmd = python_command(
            "autopilot.cli", "--sim", line.removeprefix("plant listening on "), "--script", "0:0,0,5",
            "--clock", clock, "--gcs-port", "0", "--api-port", "0", "--log-dir", str(work), "--no-tlog",
        )  # fmt: skip
        autopilot = Child("autopilot", ap_cmd, cwd=REPO)
        kids.append(autopilot)
        _, gcs_line = autopilot.wait_line(r"gcs link on 127\.0\.0\.1:\d+", 60.0)
        port = int(gcs_line.split("gcs link on 127.0.0.1:")[1].split(",")[0])
        autopilot.wait_line(r"status t=\S+ s armed pos_enu=\(\S+, \S+, [34]\.", 60.0)
        gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        gcs.bind(("127.0.0.1", 0))
        gcs.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        gcs.setblocking(False)
        to = ("127.0.0.1", port)
        me = MavlinkCodec(255, 190)
        hb = me.encode(me.mav.heartbeat_encode(m2.MAV_TYPE_GCS, m2.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        rss0 = _rss_mb(autopilot.pid)
        rng = random.Random(1)
        others = [MavlinkCodec(s, 1) for s in rng.sample(range(2, 250), 50)]
        foreign = [
            o.encode(o.mav.heartbeat_encode(m2.MAV_TYPE_QUADROTOR, m2.MAV_AUTOPILOT_PX4, 0, 0, 4))
            for o in others
        ]
        acks = texts = sent_hb = sent_cmd = 0
        texts_by_s: dict[int, int] = {}
        last_hb = 0.0
        t0 = time.monotonic()
        while (now := time.monotonic()) - t0 < 2 * seconds + 1.0:  # 1 s more for the last answers
            if now - last_hb >= 1.0:
                gcs.sendto(hb, to)
                last_hb = now
            if flood and now - t0 < seconds and (rate_hz <= 0 or sent_hb < (now - t0) * rate_hz):
                for _ in range(50):
                    gcs.sendto(foreign[sent_hb % len(foreign)], to)
                    sent_hb += 1
            elif flood and now - t0 < 2 * seconds and sent_cmd < (now - t0 - seconds) * 1000:
                msg = me.mav.command_long_encode(
                    1, 1, m2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 7, 0, 0, 0, 0, 0, sent_cmd
                )
                gcs.sendto(me.encode(msg), to)
                sent_cmd += 1
            else:
                time.sleep(0.0005)
            while True:
                try:
                    data = gcs.recv(65535)
                except BlockingIOError:
                    break
                for msg in me.decode_datagram(data):
                    kind = msg.get_type()
                    if kind == "COMMAND_ACK" and msg.command == m2.MAV_CMD_COMPONENT_ARM_DISARM:
                        acks += 1
                    elif kind == "STATUSTEXT":
                        texts += 1
                        second = int(time.monotonic() - t0)
                        texts_by_s[second] = texts_by_s.get(second, 0) + 1
        rss1 = _rss_mb(autopilot.pid)
        autopilot.terminate()
        autopilot.exit_code(30.0)
        log = autopilot.text()
    summary = json.loads((work / "summary.json").read_text(encoding="utf-8"))
    lh = summary["loop_health"]
    return Outcome(
        loop={k: lh[k] for k in ("late_p50_us", "late_p99_us", "late_max_us", "overruns", "ticks")},
        heartbeats_per_s=sent_hb / seconds,
        commands_sent=sent_cmd,
        commands_handled=int(summary["ground_links"]["gcs"]["commands_handled"]),
        acks=acks,
        texts_per_s_max=max((n for s, n in texts_by_s.items() if s >= seconds + 1), default=0),
        failsafe="Failsafe:" in log,
        failsafes=sorted(
            {
                line.split("Failsafe:", 1)[1].split("[t=")[0].strip()
                for line in log.splitlines()
                if "Failsafe:" in line
            }
        ),
        rss_growth_mb=rss1 - rss0,
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each flood phase (default 10)")
    ap.add_argument(
        "--rate", type=float, default=50_000.0, help="foreign HEARTBEAT/s (default 50000; 0 unpaced)"
    )
    ap.add_argument("--speed-factor", type=float, default=1.0, help="1 real time (default), 0 lockstep")
    args = ap.parse_args(argv)
    foreign, gcs = link_cost_us(m2.MAV_TYPE_QUADROTOR), link_cost_us(m2.MAV_TYPE_GCS)
    print(f"ground link, one HEARTBEAT datagram: another vehicle's {foreign:.2f} µs, a ground station's "
          f"{gcs:.2f} µs (ratio {gcs / foreign:.1f})")  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="flood-") as tmp:
        quiet = one_run(Path(tmp) / "quiet", args.seconds, False, args.speed_factor)
        flood = one_run(Path(tmp) / "flood", args.seconds, True, args.speed_factor, args.rate)
    print(f"{'':26}{'quiet':>12}{'flood':>12}")
    for key in ("late_p50_us", "late_p99_us", "late_max_us", "overruns", "ticks"):
        print(f"{key:26}{quiet.loop[key]:>12.0f}{flood.loop[key]:>12.0f}")
    print(f"{'foreign HEARTBEAT/s':26}{'':>12}{flood.heartbeats_per_s:>12.0f}")
    print(f"{'COMMAND_LONG sent':26}{'':>12}{flood.commands_sent:>12}")
    print(f"{'COMMAND_LONG handled':26}{'':>12}{flood.commands_handled:>12}")
    print(f"{'  lost on UDP':26}{'':>12}{flood.commands_sent - flood.commands_handled:>12}")
    print(f"{'COMMAND_ACK received':26}{'':>12}{flood.acks:>12}")
    print(f"{'STATUSTEXT/s (max)':26}{'':>12}{flood.texts_per_s_max:>12}")
    print(f"{'failsafe':26}{quiet.failsafe!s:>12}{flood.failsafe!s:>12}  {'; '.join(flood.failsafes)}")
    print(f"{'RSS growth MB':26}{quiet.rss_growth_mb:>12.1f}{flood.rss_growth_mb:>12.1f}")
    ok = flood.acks == flood.commands_handled and not flood.failsafe and flood.texts_per_s_max <= 10
    print("OK" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
