#!/usr/bin/env python3
"""Fuzz a real vehicle's ground link with seeded, bounded hostile datagrams (loopback only).

    python tools/fuzz_mavlink.py [--datagrams N] [--seed S] [--json FILE]

Starts a plant and an autopilot (lockstep) on ephemeral ports, waits until the vehicle is ready, takes
a snapshot of what must not change (armed, mode, system status, landed state, a parameter, the stored
mission count), then sends N datagrams to the ground link, in batches of 50 each closed by a PING
sentinel (the socket buffer would drop part of a larger burst): half structured mutations of every
message the vehicle handles (``tools/mavlink_mutations.py``: bad CRC, truncations, wrong lengths,
unknown ids, unknown incompatibility flags, a signed flag with no trailer, sender id 0), half random
bytes (half of those starting with MAVLink 2's 0xFD). Then it checks the snapshot, that the vehicle
still answers, that no process died and no service raised, and prints what the autopilot counted by
kind (its ``summary.json``). Exit status 0 when all holds.

CI runs a short run (tests/sitl/test_fuzz.py); ``--datagrams 1000000`` is the matrix's A1 size.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import socket
import sys
import time
from collections import Counter
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

from pymavlink.dialects.v20 import common as m2

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from autopilot.mavlink.codec import MavlinkCodec  # noqa: E402
from sitl.supervisor import Child, children, python_command  # noqa: E402
from tools.mavlink_mutations import MUTATIONS, handled_frames, mutate  # noqa: E402

BATCH = 50


class Gcs:
    """A raw ground station socket with a PING-sentinel exchange."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.to = ("127.0.0.1", port)
        self.codec = MavlinkCodec(255, 190)
        self.seq = 0
        self._hb_s = -1e9

    def send(self, msg: Any) -> None:
        self.sock.sendto(self.codec.encode(msg), self.to)

    def exchange(self, *msgs: Any, timeout_s: float = 5.0) -> list[Any]:
        """``msgs`` then a PING; what came back until its answer (a 1 Hz HEARTBEAT goes first)."""
        mav = self.codec.mav
        if time.monotonic() - self._hb_s >= 1.0:
            self.send(mav.heartbeat_encode(m2.MAV_TYPE_GCS, m2.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            self._hb_s = time.monotonic()
        for m in msgs:
            self.send(m)
        self.seq += 1
        self.send(mav.ping_encode(self.seq, self.seq, 0, 0))
        out: list[Any] = []
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                break
            for msg in self.codec.decode_datagram(data):
                if msg.get_type() == "PING" and msg.seq == self.seq and msg.target_system == 255:
                    return out
                out.append(msg)
        raise RuntimeError(f"no answer to the PING sentinel within {timeout_s} s")

    def snapshot(self) -> dict[str, Any]:
        """What must not change: armed, custom mode, system status, landed state, a parameter, the
        mission count."""
        mav = self.codec.mav
        req = m2.MAV_CMD_REQUEST_MESSAGE
        self.seq += 1
        nonce = float(self.seq)  # param 7 differs per request: never taken for a retransmission
        got = self.exchange(
            mav.command_long_encode(1, 1, req, 0, m2.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, nonce),
            mav.command_long_encode(1, 1, req, 0, m2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 0, 0, 0, 0, 0, nonce),
            mav.param_request_read_encode(1, 1, b"MPC_XY_CRUISE", -1),
            mav.mission_request_list_encode(1, 1, 0),
        )
        hb = [m for m in got if m.get_type() == "HEARTBEAT"][-1]
        ext = [m for m in got if m.get_type() == "EXTENDED_SYS_STATE"][-1]
        param = [m for m in got if m.get_type() == "PARAM_VALUE"][-1]
        count = [m for m in got if m.get_type() == "MISSION_COUNT"][-1]
        self.exchange(mav.mission_ack_encode(1, 1, 0, 0))  # end the download
        return {
            "armed": bool(hb.base_mode & m2.MAV_MODE_FLAG_SAFETY_ARMED),
            "custom_mode": hb.custom_mode,
            "system_status": hb.system_status,
            "landed_state": ext.landed_state,
            "MPC_XY_CRUISE": param.param_value,
            "mission_count": count.count,
        }


def datagrams(seed: int, n: int) -> tuple[list[bytes], Counter[str]]:
    """``n`` hostile datagrams (seeded) and how many of each mutation (``random`` for random bytes)."""
    rng = random.Random(seed)
    out: list[bytes] = []
    kinds: Counter[str] = Counter()
    names = sorted(MUTATIONS)
    frames: list[bytes] = []
    while len(out) < n:
        if rng.random() < 0.5:
            if not frames:
                frames = handled_frames(rng)
            name = rng.choice(names)
            out.append(mutate(frames.pop(), name, rng))
            kinds[name] += 1
        else:
            data = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300)))
            out.append(b"\xfd" + data if rng.random() < 0.5 else data)
            kinds["random"] += 1
    return out, kinds


def run(n: int, seed: int, out_dir: Path) -> dict[str, Any]:
    """The fuzz run; its figures (``ok`` says whether everything held)."""
    with children() as kids:
        plant = Child(
            "plant", python_command("sitl.cli", "plant", "--port", "0", "--seed", str(seed)), cwd=REPO
        )
        kids.append(plant)
        _, line = plant.wait_line(r"^plant listening on 127\.0\.0\.1:\d+$", 60.0, stream="out")
        ap_cmd = python_command(
            "autopilot.cli", "--sim", line.removeprefix("plant listening on "), "--gcs-port", "0",
            "--api-port", "0", "--log-dir", str(out_dir), "--no-tlog",
        )  # fmt: skip
        autopilot = Child("autopilot", ap_cmd, cwd=REPO)
        kids.append(autopilot)
        _, gcs_line = autopilot.wait_line(r"gcs link on 127\.0\.0\.1:\d+", 60.0)
        gcs = Gcs(int(gcs_line.split("gcs link on 127.0.0.1:")[1].split(",")[0]))
        deadline = time.monotonic() + 60.0
        while True:  # ready: the pre-arm check passes
            status = [m for m in gcs.exchange() if m.get_type() == "SYS_STATUS"]
            if status and status[-1].onboard_control_sensors_health & m2.MAV_SYS_STATUS_PREARM_CHECK:
                break
            if time.monotonic() > deadline:
                raise RuntimeError("vehicle not ready within 60 s")
        before = gcs.snapshot()
        data, kinds = datagrams(seed, n)
        t0 = time.monotonic()
        for start in range(0, len(data), BATCH):
            for d in data[start : start + BATCH]:
                gcs.sock.sendto(d, gcs.to)
            gcs.exchange()
        fuzz_s = time.monotonic() - t0
        after = gcs.snapshot()
        alive = plant.running and autopilot.running
        autopilot.terminate()
        autopilot.exit_code(30.0)
        log = autopilot.text()
    summary = json.loads((out_dir / "summary.json").read_text(encoding="utf-8"))
    link = summary["ground_links"]["gcs"]
    raised = log.count("Traceback") + log.count(" failed on ")
    result = {
        "datagrams": len(data),
        "sent_by_mutation": dict(sorted(kinds.items())),
        "refused_by_kind": dict(sorted(link["by_kind"].items())),
        "bad_datagrams": link["bad_datagrams"],
        "datagrams_per_s": round(len(data) / fuzz_s),
        "processes_alive": alive,
        "exceptions": raised,
        "state_changes": sum(1 for k in before if not _same(before[k], after[k])),
        "before": before,
        "after": after,
    }
    result["ok"] = alive and raised == 0 and result["state_changes"] == 0
    return result


def _same(a: Any, b: Any) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--datagrams", type=int, default=20_000, help="how many (default 20000)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", type=Path, help="write the figures here")
    args = ap.parse_args(argv)
    if not 1 <= args.datagrams <= 10_000_000:
        print("fuzz_mavlink: --datagrams must be in 1..10000000", file=sys.stderr)
        return 2
    with TemporaryDirectory(prefix="fuzz-") as tmp:
        result = run(args.datagrams, args.seed, Path(tmp))
    for key in ("datagrams", "datagrams_per_s", "processes_alive", "exceptions", "state_changes"):
        print(f"{key:18} {result[key]}")
    print(f"{'sent':18} {result['sent_by_mutation']}")
    print(f"{'refused by kind':18} {result['refused_by_kind']} ({result['bad_datagrams']} datagrams)")
    print("OK" if result["ok"] else "FAILED")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
