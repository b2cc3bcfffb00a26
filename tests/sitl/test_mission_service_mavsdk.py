"""The mission protocol service against the real MAVSDK 4.1.0 library (its C++ core through ctypes) over UDP
on 127.0.0.1: a tiny asyncio vehicle serves the mission service of ``tests/mission_plans``. The sans-I/O
protocol tests are ``tests/unit/test_mission_service.py``."""

from __future__ import annotations

import asyncio
import socket
import time
from dataclasses import astuple
from typing import cast

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync, MissionRawError, MissionRawResult
from mavsdk.plugins.mission_raw import MissionItem as RawItem
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.codec import MAVLinkMessage
from autopilot.mavlink.service import Address, Outgoing
from autopilot.nav.mission import Frame, MissionItem, MissionState
from tests.mission_plans import FENCE, MISSION, Bench, fence_plan, make_bench, mavsdk_mission, rally_plan, wp

pytestmark = pytest.mark.sitl


_CAPABILITIES = (
    mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)


class FakeVehicle(asyncio.DatagramProtocol):
    """The least PX4 MAVSDK needs to see, with mission messages routed to a :class:`MissionService`.

    Sends HEARTBEAT (quadrotor, PX4, custom mode enabled) from 1/1, answers REQUEST_MESSAGE(148) and
    REQUEST_AUTOPILOT_CAPABILITIES with AUTOPILOT_VERSION (MISSION_INT set), every other command with
    UNSUPPORTED, and runs the service's poll every 20 ms. Replies go from the socket it listens on.
    """

    def __init__(self, bench: Bench) -> None:
        self.bench = bench
        self.codec = bench.vehicle
        self.peers: list[Address] = []
        self.transport: asyncio.DatagramTransport | None = None
        self.received: list[str] = []

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: Address) -> None:
        if addr not in self.peers:
            self.peers.append(addr)
        now_us = time.monotonic_ns() // 1000
        for msg in self.codec.decode_datagram(data):
            self.received.append(msg.get_type())
            if msg.get_type() == "COMMAND_LONG":
                self.command(msg, addr)
            else:
                self.send(self.bench.service.handle(msg, addr, now_us))

    def command(self, msg: MAVLinkMessage, addr: Address) -> None:
        mav = self.codec.mav
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        asks_version = (msg.command == mavlink2.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == 148) or (
            msg.command == mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
        )
        result = mavlink2.MAV_RESULT_ACCEPTED if asks_version else mavlink2.MAV_RESULT_UNSUPPORTED
        replies = [Outgoing(mav.command_ack_encode(msg.command, result, 0, 0, sysid, compid), addr)]
        if asks_version:
            version = mav.autopilot_version_encode(
                _CAPABILITIES, (1 << 24) | (15 << 16) | 0xFF, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1
            )
            replies.append(Outgoing(version, addr))
        self.send(replies)

    def send(self, outgoing: list[Outgoing]) -> None:
        assert self.transport is not None
        for out in outgoing:
            data = self.codec.encode(out.msg)
            for peer in [out.to] if out.to is not None else self.peers:
                self.transport.sendto(data, peer)

    async def run(self) -> None:
        """Heartbeat at 2 Hz and service poll at 50 Hz, until cancelled."""
        mav = self.codec.mav
        next_heartbeat = 0.0
        while True:
            now = time.monotonic()
            if now >= next_heartbeat:
                next_heartbeat = now + 0.5
                heartbeat = mav.heartbeat_encode(
                    mavlink2.MAV_TYPE_QUADROTOR,
                    mavlink2.MAV_AUTOPILOT_PX4,
                    mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    (4 << 16) | (3 << 24),  # AUTO.LOITER
                    mavlink2.MAV_STATE_STANDBY,
                )
                self.send([Outgoing(heartbeat, None)])
            self.send(self.bench.service.poll(time.monotonic_ns() // 1000))
            await asyncio.sleep(0.02)


def _raw_items(items: list[MissionItem]) -> list[RawItem]:
    return [RawItem(*astuple(item)) for item in items]


def _assert_raw_equal(got: list[RawItem], sent: list[MissionItem]) -> None:
    assert len(got) == len(sent)
    for raw, item in zip(got, sent, strict=True):
        back = MissionItem(*(getattr(raw, name) for name in MissionItem.__dataclass_fields__))
        assert back.wire_equal(item), f"{raw} != {item}"


async def test_mavsdk_4_1_0_mission_fence_rally_end_to_end() -> None:
    """MAVSDK 4.1.0 (the C++ core through ctypes) uploads, downloads, clears and sets current over UDP."""
    bench = make_bench(current_interval_us=1_000_000)
    loop = asyncio.get_running_loop()
    transport, vehicle = await loop.create_datagram_endpoint(
        lambda: FakeVehicle(bench), local_addr=("127.0.0.1", 0), family=socket.AF_INET
    )
    port = transport.get_extra_info("sockname")[1]
    ticker = asyncio.create_task(vehicle.run())
    try:
        async with asyncio.timeout(60):
            config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
            async with Mavsdk(config) as mavsdk:
                # udpout: MAVSDK sends its heartbeats to our socket, so no port has to be agreed first
                await mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}")
                system = await mavsdk.first_autopilot(timeout_s=10.0)
                assert system is not None
                raw = MissionRawAsync(system)

                for frame in (Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT):
                    mission = mavsdk_mission(frame)
                    await raw.upload_mission(_raw_items(mission))
                    assert all(
                        a.wire_equal(b) for a, b in zip(bench.store.items(MISSION), mission, strict=True)
                    )
                    _assert_raw_equal(await raw.download_mission(), mission)

                await raw.upload_geofence(_raw_items(fence_plan()))
                await raw.upload_rally_points(_raw_items(rally_plan()))
                _assert_raw_equal(await raw.download_geofence(), fence_plan())
                _assert_raw_equal(await raw.download_rallypoints(), rally_plan())
                _assert_raw_equal(await raw.download_mission(), mavsdk_mission(Frame.GLOBAL_RELATIVE_ALT_INT))

                await raw.set_current_mission_item(4)
                assert bench.store.current_seq == 4

                # progress as the executor will report it: the 1 Hz MISSION_CURRENT stream carries the
                # store's current item and the remembered state; MISSION_ITEM_REACHED when it decides
                progress = raw.subscribe_mission_progress()
                bench.store.set_current(6)
                seen = await anext(progress)
                assert (seen.current, seen.total) == (6, 9)
                assert not await raw.is_mission_finished()
                bench.store.set_current(8)
                now_us = time.monotonic_ns() // 1000
                vehicle.send([bench.service.item_reached(8)])
                vehicle.send([bench.service.mission_current(now_us, mission_state=MissionState.COMPLETE)])
                while (seen.current, seen.total) != (9, 9):  # finished: current becomes total
                    seen = await anext(progress)
                # the progress and MAVSDK's finished flag are updated from two messages (ITEM_REACHED,
                # then MISSION_CURRENT COMPLETE) on MAVSDK's own thread: once in 4 CI runs the flag lagged
                # the 9/9 progress, so the test waits for it (bounded) rather than reading it once
                async with asyncio.timeout(2.0):
                    while not await raw.is_mission_finished():
                        await asyncio.sleep(0.01)
                await progress.aclose()

                bad = mavsdk_mission(Frame.GLOBAL_RELATIVE_ALT)
                bad[5] = wp(5, Frame.GLOBAL_RELATIVE_ALT, x=950_000_000)
                with pytest.raises(MissionRawError) as refused:
                    await raw.upload_mission(_raw_items(bad))
                assert refused.value.result == MissionRawResult.INVALID_ARGUMENT
                assert bench.store.count(MISSION) == 9  # the old mission is kept

                await raw.clear_mission()
                assert bench.store.count(MISSION) == 0
                assert await raw.download_mission() == []
                assert bench.store.count(FENCE) == 4  # clearing the mission leaves the fence
    finally:
        ticker.cancel()
        with pytest.raises(asyncio.CancelledError):
            await ticker
        transport.close()
    assert "MISSION_REQUEST" not in vehicle.received  # MAVSDK only speaks the INT protocol
