"""What ``mavlink-mqtt`` costs and how fast it is, on loopback with a real Mosquitto.

Two phases, side by side in one run:

* **fleet**: ``sitl run --count K`` in real time (autopilots on the wall clock) and the bridge at its
  default rates: the bridge's CPU (its process's user+system time over the wall time) per vehicle, the
  messages it published, and the command round trip (operator publish → broker → bridge → vehicle →
  COMMAND_ACK → bridge → broker → operator) of ``set_mode AUTO.LOITER`` to each hovering vehicle.
* **latency**: synthetic vehicles in this process send GLOBAL_POSITION_INT at 10 Hz stamped with
  ``time_boot_ms`` = CLOCK_MONOTONIC (shared by every process on the machine), the bridge publishes every
  update (``--rate position=0``), and the subscriber's receive time minus that stamp is the MAVLink →
  subscriber latency; the synthetic vehicles also ACK commands at once, so their round trip is the
  bridge's and broker's share alone.

    python tools/bench_bridge.py [--vehicles 3] [--seconds 30] [--latency-vehicles 10]

Needs Debian's mosquitto (``tools/bootstrap_mosquitto.sh``).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pymavlink.dialects.v20 import common as m2  # noqa: E402

from autopilot.mavlink.codec import MavlinkCodec  # noqa: E402
from autopilot.mavlink.px4_modes import custom_mode  # noqa: E402
from autopilot.nav.types import FlightMode  # noqa: E402
from sitl.supervisor import Child  # noqa: E402
from tests.mqtt.broker import Mosquitto  # noqa: E402
from tests.mqtt.operator import Operator, operator  # noqa: E402
from tests.mqtt.test_bridge import free_udp_port, start_bridge  # noqa: E402

INSTANCE = 60


def _cpu_s(pid: int) -> float:
    """User + system CPU of a process so far [s]."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, round(q * (len(s) - 1)))]


async def _round_trips(op: Operator, sysids: list[int], n: int) -> list[float]:
    rtts: list[float] = []
    for _ in range(n):
        for sysid in sysids:
            t0 = time.perf_counter()
            ack = await op.command(sysid, "set_mode", 10.0, mode="AUTO.LOITER")
            if ack["result"] != "ACCEPTED":
                raise RuntimeError(f"set_mode to {sysid}: {ack}")
            rtts.append((time.perf_counter() - t0) * 1000.0)
    return rtts


async def fleet_phase(broker: Mosquitto, k: int, seconds: float, work: Path) -> dict[str, float]:
    """Real fleet, default rates: bridge CPU per vehicle, publish rate, command round trip."""
    port = free_udp_port()
    cmd = [
        sys.executable,
        "-m",
        "sitl.cli",
        "run",
        "--count",
        str(k),
        "--speed-factor",
        "1",
        "--instance",
        str(INSTANCE),
        "--log-dir",
        str(work / "fleet"),
        "--script",
        "0:0,0,3",
        f"--autopilot-arg=--gcs-remote=127.0.0.1:{port}",
        "--autopilot-arg=--clock=wall",
    ]
    run = Child("sitl run", cmd, cwd=REPO, new_session=True)
    bridge = start_bridge(f"mqtt://bridge@127.0.0.1:{broker.port}", broker.password("bridge"), udp_port=port)
    sysids = [INSTANCE + 1 + i for i in range(k)]
    try:
        async with operator(broker, ["mavlink/#"]) as op:
            await op.wait_for(
                lambda: all(op.latest(f"{s}/telemetry/state") for s in sysids), 120.0, "the fleet"
            )
            await op.wait_for(
                lambda: all(
                    (op.latest(f"{s}/telemetry/position") or {}).get("rel_alt_m", 0) > 2.5 for s in sysids
                ),
                60.0,
                "the fleet hovering",
            )
            n0 = sum(len(h) for h in op.history.values())
            cpu0, t0 = _cpu_s(bridge.pid), time.monotonic()
            await asyncio.sleep(seconds)  # the measurement window (a duration, not a wait for a condition)
            cpu1, t1 = _cpu_s(bridge.pid), time.monotonic()
            received = sum(len(h) for h in op.history.values()) - n0
            rtts = await _round_trips(op, sysids, 10)
    finally:
        bridge.kill()
        run.signal_group(signal.SIGINT)
        with contextlib.suppress(Exception):
            run.exit_code(60.0)
        run.kill()
    cpu_pct = 100.0 * (cpu1 - cpu0) / (t1 - t0)
    return {
        "vehicles": k,
        "cpu_pct": cpu_pct,
        "cpu_pct_per_vehicle": cpu_pct / k,
        "msgs_per_s": received / (t1 - t0),
        "rtt_p50_ms": statistics.median(rtts),
        "rtt_p99_ms": _pct(rtts, 0.99),
        "rtt_n": len(rtts),
    }


class _Synthetic(asyncio.DatagramProtocol):
    """N vehicles on one socket each: HEARTBEAT 1 Hz, GLOBAL_POSITION_INT 10 Hz, ACK every command."""

    def __init__(self, sysid: int) -> None:
        self.codec = MavlinkCodec(sysid, 1)
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        for msg in self.codec.decode_datagram(data):
            if msg.get_type() == "COMMAND_LONG" and self.transport is not None:
                ack = self.codec.mav.command_ack_encode(
                    msg.command, m2.MAV_RESULT_ACCEPTED, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
                )
                self.transport.sendto(self.codec.encode(ack), addr)

    def send(self, msg: object, to: tuple[str, int]) -> None:
        if self.transport is not None:
            self.transport.sendto(self.codec.encode(msg), to)


async def _heartbeats(vehicles: list[_Synthetic], to: tuple[str, int]) -> None:
    while True:
        for v in vehicles:
            v.send(
                v.codec.mav.heartbeat_encode(
                    m2.MAV_TYPE_QUADROTOR,
                    m2.MAV_AUTOPILOT_PX4,
                    m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    custom_mode(FlightMode.AUTO_LOITER),
                    3,
                ),
                to,
            )
        await asyncio.sleep(1.0)


async def latency_phase(broker: Mosquitto, k: int, seconds: float) -> dict[str, float]:
    """Synthetic vehicles, every position update published: MAVLink → subscriber latency."""
    port = free_udp_port()
    bridge = start_bridge(
        f"mqtt://bridge@127.0.0.1:{broker.port}",
        broker.password("bridge"),
        "--rate",
        "position=0",
        udp_port=port,
    )
    bridge.wait_line("broker session up", 30.0)
    loop = asyncio.get_running_loop()
    vehicles = []
    for i in range(k):
        _, proto = await loop.create_datagram_endpoint(
            lambda i=i: _Synthetic(100 + i), local_addr=("127.0.0.1", 0)
        )
        vehicles.append(proto)
    to = ("127.0.0.1", port)
    lat: list[float] = []
    try:
        async with operator(broker, ["mavlink/+/telemetry/position", "mavlink/+/command_ack"]) as op:
            hb = asyncio.create_task(_heartbeats(vehicles, to))
            counts = dict.fromkeys(range(k), 0)
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                ms = int(time.clock_gettime(time.CLOCK_MONOTONIC) * 1000.0)
                for i, v in enumerate(vehicles):
                    pos = v.codec.mav.global_position_int_encode(
                        ms, 473977420, 85455940, 490000, 2000, 0, 0, 0, 0
                    )
                    v.send(pos, to)
                    counts[i] += 1
                await asyncio.sleep(0.1)
            rtts = await _round_trips(op, [v.codec.system_id for v in vehicles], 10)
            hb.cancel()
            # latency of every position received, from the receive log the operator keeps
            for v in vehicles:
                for p, t_rx in zip(
                    op.history.get(f"mavlink/{v.codec.system_id}/telemetry/position", []),
                    op.arrivals.get(f"mavlink/{v.codec.system_id}/telemetry/position", []),
                    strict=True,
                ):
                    lat.append(t_rx - p["time_boot_ms"])
    finally:
        bridge.kill()
    sent = sum(counts.values())
    return {
        "vehicles": k,
        "positions_sent": sent,
        "positions_received": len(lat),
        "lat_p50_ms": statistics.median(lat),
        "lat_p99_ms": _pct(lat, 0.99),
        "lat_max_ms": max(lat),
        "rtt_p50_ms": statistics.median(rtts),
        "rtt_p99_ms": _pct(rtts, 0.99),
    }


async def main_async(args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        broker = Mosquitto(Path(tmp) / "mosquitto", log_all=False)
        broker.start()
        try:
            lat = await latency_phase(broker, args.latency_vehicles, args.seconds)
            fleet = await fleet_phase(broker, args.vehicles, args.seconds, Path(tmp))
        finally:
            broker.stop()
    print(f"{'phase':<10} {'figure':<44} value")
    print(f"{'latency':<10} {'synthetic vehicles, position at 10 Hz each':<44} {lat['vehicles']}")
    print(
        f"{'latency':<10} {'positions sent / received by the subscriber':<44} "
        f"{lat['positions_sent']} / {lat['positions_received']}"
    )
    print(
        f"{'latency':<10} {'MAVLink -> subscriber p50 / p99 / max [ms]':<44} "
        f"{lat['lat_p50_ms']:.2f} / {lat['lat_p99_ms']:.2f} / {lat['lat_max_ms']:.2f}  (target p99 <= 20)"
    )
    print(
        f"{'latency':<10} {'command round trip p50 / p99 [ms]':<44} "
        f"{lat['rtt_p50_ms']:.2f} / {lat['rtt_p99_ms']:.2f}"
    )
    print(f"{'fleet':<10} {'sitl run --count K, real time, hovering':<44} K = {fleet['vehicles']}")
    print(
        f"{'fleet':<10} {'bridge CPU [% of one core] total / per vehicle':<44} "
        f"{fleet['cpu_pct']:.1f} / {fleet['cpu_pct_per_vehicle']:.1f}"
    )
    print(f"{'fleet':<10} {'messages delivered to the subscriber [1/s]':<44} {fleet['msgs_per_s']:.0f}")
    print(
        f"{'fleet':<10} {'command round trip p50 / p99 [ms] (n)':<44} "
        f"{fleet['rtt_p50_ms']:.2f} / {fleet['rtt_p99_ms']:.2f} ({fleet['rtt_n']:.0f})"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vehicles", type=int, default=3, help="real SITL vehicles in the fleet phase")
    ap.add_argument(
        "--latency-vehicles", type=int, default=10, help="synthetic vehicles in the latency phase"
    )
    ap.add_argument("--seconds", type=float, default=30.0, help="measurement window of each phase [s]")
    asyncio.run(main_async(ap.parse_args()))


if __name__ == "__main__":
    main()
