"""Mission protocol service: real MAVLink 2 frames from a GCS-side codec.

The sans-I/O tests play the GCS (MAVSDK's sysid 245 / compid 190) with a second :class:`MavlinkCodec`:
every message is pymavlink-encoded, decoded by the vehicle's codec, handled, and every answer is
encoded again and decoded by the GCS codec, so field types and float32 rounding are the wire's.
The real MAVSDK 4.1.0 library against a tiny asyncio vehicle on 127.0.0.1 is
``tests/sitl/test_mission_service_mavsdk.py``; the plans and the bench are ``tests/mission_plans.py``.
"""

from __future__ import annotations

import math
import random
import struct
from dataclasses import astuple, replace

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.mission_service import NO_MISSION_TOTAL
from autopilot.mavlink.service import Address, Outgoing
from autopilot.nav.mission import (
    Command,
    Frame,
    MissionItem,
    MissionResult,
    MissionState,
    MissionStore,
    MissionType,
    validate_item,
    validate_plan,
)
from tests.mission_plans import (
    FENCE,
    LAT0,
    LON0,
    MISSION,
    NAN,
    RALLY,
    RETRIES,
    TIMEOUT_US,
    Bench,
    cmd,
    fence_plan,
    make_bench,
    mavsdk_mission,
    rally_plan,
    wp,
)

GCS_ADDRESS: Address = ("127.0.0.1", 14550)
OTHER_ADDRESS: Address = ("127.0.0.1", 14551)


# --- a GCS over real frames ------------------------------------------------------------------------


class Gcs:
    """A ground station talking to the bench through encode → decode_datagram → handle → encode → decode."""

    def __init__(self, bench: Bench, sysid: int = 245, compid: int = 190, address: Address = GCS_ADDRESS):
        self.bench = bench
        self.codec = MavlinkCodec(sysid, compid)
        self.address = address
        self.routes: list[Address | None] = []  # `to` of every answer received, in order

    @property
    def mav(self) -> mavlink2.MAVLink:
        return self.codec.mav

    def _receive(self, outgoing: list[Outgoing]) -> list[MAVLinkMessage]:
        got: list[MAVLinkMessage] = []
        for out in outgoing:
            if out.to not in (None, self.address):
                continue
            self.routes.append(out.to)
            got += self.codec.decode_datagram(self.bench.vehicle.encode(out.msg))
        return got

    def send(self, msg: MAVLinkMessage, now_us: int = 0) -> list[MAVLinkMessage]:
        """Messages the vehicle sends back (to us or to everyone) for ``msg``."""
        decoded = self.bench.vehicle.decode_datagram(self.codec.encode(msg))
        assert len(decoded) == 1
        return self._receive(self.bench.service.handle(decoded[0], self.address, now_us))

    def poll(self, now_us: int) -> list[MAVLinkMessage]:
        return self._receive(self.bench.service.poll(now_us))

    # --- message builders ---

    def count(self, n: int, mission_type: int = MISSION, target: tuple[int, int] = (1, 1)) -> MAVLinkMessage:
        return self.mav.mission_count_encode(target[0], target[1], n, mission_type)

    def item(self, item: MissionItem, target: tuple[int, int] = (1, 1)) -> MAVLinkMessage:
        return self.mav.mission_item_int_encode(target[0], target[1], *astuple(item))

    def request_list(self, mission_type: int = MISSION) -> MAVLinkMessage:
        return self.mav.mission_request_list_encode(1, 1, mission_type)

    def request_int(self, seq: int, mission_type: int = MISSION) -> MAVLinkMessage:
        return self.mav.mission_request_int_encode(1, 1, seq, mission_type)

    def ack(self, result: int = MissionResult.ACCEPTED, mission_type: int = MISSION) -> MAVLinkMessage:
        return self.mav.mission_ack_encode(1, 1, result, mission_type)

    # --- whole operations, as MAVSDK runs them ---

    def upload(self, items: list[MissionItem], mission_type: int = MISSION, now_us: int = 0) -> int:
        """Upload ``items``; the MISSION_ACK type. Checks the vehicle asks for 0, 1, … n−1 in order."""
        replies = self.send(self.count(len(items), mission_type), now_us)
        asked: list[int] = []
        for _ in range(len(items) + 1):
            ack = one(replies, "MISSION_ACK", allow_missing=True)
            if ack is not None:
                assert ack.mission_type == mission_type
                assert (ack.target_system, ack.target_component) == (245, 190) or self.codec.system_id != 245
                assert asked == list(range(len(asked)))
                return int(ack.type)
            request = one(replies, "MISSION_REQUEST_INT")
            assert request.mission_type == mission_type
            asked.append(request.seq)
            replies = self.send(self.item(items[request.seq]), now_us)
        raise AssertionError("upload did not end with a MISSION_ACK")

    def download(self, mission_type: int = MISSION, now_us: int = 0) -> list[MAVLinkMessage]:
        """Download the plan: MISSION_ITEM_INT messages in order (then our MISSION_ACK ACCEPTED)."""
        count = one(self.send(self.request_list(mission_type), now_us), "MISSION_COUNT")
        assert count.mission_type == mission_type
        got = []
        for seq in range(count.count):
            item = one(self.send(self.request_int(seq, mission_type), now_us), "MISSION_ITEM_INT")
            assert item.seq == seq
            got.append(item)
        assert self.send(self.ack(MissionResult.ACCEPTED, mission_type), now_us) == []
        return got


def of_type(msgs: list[MAVLinkMessage], name: str) -> list[MAVLinkMessage]:
    return [m for m in msgs if m.get_type() == name]


def one(msgs: list[MAVLinkMessage], name: str, *, allow_missing: bool = False) -> MAVLinkMessage:
    found = of_type(msgs, name)
    if allow_missing and not found:
        return None
    assert len(found) == 1, f"expected one {name} in {[m.get_type() for m in msgs]}"
    return found[0]


def ack_type(msgs: list[MAVLinkMessage]) -> int:
    return int(one(msgs, "MISSION_ACK").type)


def f32(value: float) -> bytes:
    return struct.pack("<f", value)


def assert_wire_equal(item_msg: MAVLinkMessage, item: MissionItem) -> None:
    """A downloaded MISSION_ITEM_INT carries exactly ``item``'s fields (floats bit-identical, NaN too)."""
    for name in ("seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type"):
        assert getattr(item_msg, name) == getattr(item, name), name
    for name in ("param1", "param2", "param3", "param4", "z"):
        assert f32(getattr(item_msg, name)) == f32(getattr(item, name)), name


# --- plans ---------------------------------------------------------------------------------------------


def geo(command: int, p1: float, mission_type: int = FENCE) -> MissionItem:
    """A positional item in frame 0 at home with ``param1`` (vertex count, radius …)."""
    return MissionItem(0, Frame.GLOBAL, command, 0, 0, p1, 0, 0, 0, LAT0, LON0, 0.0, mission_type)


def rtl(seq: int = 0) -> MissionItem:
    return MissionItem(seq, Frame.MISSION, Command.NAV_RETURN_TO_LAUNCH, 1, 1, NAN, NAN, NAN, NAN, 0, 0, 0.0)


# --- the data model --------------------------------------------------------------------------------------


def test_enums_match_pymavlink() -> None:
    for result in MissionResult:
        assert getattr(mavlink2, result.mavlink_name) == result
    for state in MissionState:
        assert getattr(mavlink2, f"MISSION_STATE_{state.name}") == state
    for frame in Frame:
        assert getattr(mavlink2, f"MAV_FRAME_{frame.name}") == frame
    for command in Command:
        assert getattr(mavlink2, f"MAV_CMD_{command.name}") == command
    for mission_type in MissionType:
        assert getattr(mavlink2, f"MAV_MISSION_TYPE_{mission_type.name}") == mission_type


@pytest.mark.parametrize(
    ("item", "expected"),
    [
        (wp(0, Frame.GLOBAL_RELATIVE_ALT), None),
        (wp(0, Frame.GLOBAL_INT, x=900_000_000, y=-1_800_000_000), None),
        (wp(0, Frame.GLOBAL_RELATIVE_ALT, x=900_000_001), MissionResult.INVALID_PARAM5_X),
        (wp(0, Frame.GLOBAL_RELATIVE_ALT, x=2**31 - 1), MissionResult.INVALID_PARAM5_X),
        (wp(0, Frame.GLOBAL_RELATIVE_ALT, y=1_800_000_001), MissionResult.INVALID_PARAM6_Y),
        (wp(0, Frame.GLOBAL_RELATIVE_ALT, z=1e6), MissionResult.INVALID_PARAM7),
        (wp(0, Frame.GLOBAL_RELATIVE_ALT, z=NAN), MissionResult.INVALID_PARAM7),
        (wp(0, Frame.GLOBAL_RELATIVE_ALT, param4=math.inf), MissionResult.INVALID_PARAM4),
        (wp(0, Frame.GLOBAL_RELATIVE_ALT, hold=-1.0), MissionResult.INVALID_PARAM1),
        (wp(0, Frame.GLOBAL_RELATIVE_ALT, hold=NAN, radius=NAN), None),
        (wp(0, 1), MissionResult.UNSUPPORTED_FRAME),  # LOCAL_NED
        (wp(0, Frame.GLOBAL_TERRAIN_ALT), MissionResult.UNSUPPORTED_FRAME),
        (wp(0, Frame.GLOBAL_TERRAIN_ALT_INT), MissionResult.UNSUPPORTED_FRAME),
        (wp(0, Frame.MISSION), MissionResult.UNSUPPORTED_FRAME),  # a position needs a global frame
        (rtl(), None),  # all params NaN: "unset"
        (cmd(0, Command.DO_CHANGE_SPEED, 1, NAN, -1, 0), MissionResult.INVALID_PARAM2),
        (cmd(0, Command.NAV_DELAY, -5, -1, -1, -1), MissionResult.INVALID_PARAM1),
        (cmd(0, Command.NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, z=math.inf), MissionResult.INVALID_PARAM7),
        (cmd(0, 177, 1, 2, 0, 0), MissionResult.UNSUPPORTED),  # DO_JUMP: skipping it would change the path
        (cmd(0, 17, 0, 0, 0, 0), MissionResult.UNSUPPORTED),  # NAV_LOITER_UNLIM
        (cmd(0, 3000, 3, 0, 0, 0), MissionResult.UNSUPPORTED),  # DO_VTOL_TRANSITION on a quad
        (fence_plan()[0], None),
        # radius 0: MAVSDK's placeholder circle (examples/geofence.py), stored as PX4 stores it
        (geo(Command.NAV_FENCE_CIRCLE_INCLUSION, 0.0), None),
        (geo(Command.NAV_FENCE_CIRCLE_EXCLUSION, 0.0), None),
        (geo(Command.NAV_FENCE_CIRCLE_INCLUSION, -0.5), MissionResult.INVALID_PARAM1),
        (geo(Command.NAV_FENCE_CIRCLE_EXCLUSION, -50.0), MissionResult.INVALID_PARAM1),
        (geo(Command.NAV_FENCE_CIRCLE_INCLUSION, NAN), MissionResult.INVALID_PARAM1),
        (geo(Command.NAV_FENCE_CIRCLE_INCLUSION, math.inf), MissionResult.INVALID_PARAM1),
        (geo(Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION, 2.0), MissionResult.INVALID_PARAM1),
        (geo(Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION, 3.5), MissionResult.INVALID_PARAM1),
        (geo(Command.NAV_FENCE_CIRCLE_INCLUSION, 50.0, MISSION), MissionResult.UNSUPPORTED),
        (geo(Command.NAV_WAYPOINT, 0.0, RALLY), MissionResult.UNSUPPORTED),
        (geo(Command.NAV_RALLY_POINT, 0.0, RALLY), None),
        (replace(wp(0, 3), current=2), MissionResult.INVALID),
        (replace(wp(0, 3), autocontinue=7), MissionResult.INVALID),
    ],
)
def test_validate_item(item: MissionItem, expected: MissionResult | None) -> None:
    rejection = validate_item(item)
    assert (rejection.result if rejection else None) == expected


def test_validate_plan_fence_structure() -> None:
    assert validate_plan(FENCE, fence_plan()) is None
    short = fence_plan()[:2] + fence_plan()[3:]  # a "3-vertex" polygon of 2 vertices, then the circle
    renumbered = [replace(item, seq=i) for i, item in enumerate(short)]
    rejection = validate_plan(FENCE, renumbered)
    assert rejection is not None
    assert rejection.result == MissionResult.INVALID_PARAM1
    gap = [fence_plan()[0], fence_plan()[2]]
    rejection = validate_plan(FENCE, gap)
    assert rejection is not None
    assert rejection.result == MissionResult.INVALID_SEQUENCE


def test_store_replace_clear_current() -> None:
    store = MissionStore()
    assert store.items(MISSION) == ()
    assert store.current_seq == 0
    assert not store.set_current(0)
    items = mavsdk_mission(Frame.GLOBAL_RELATIVE_ALT)
    items[0] = replace(items[0], current=0)
    items[5] = replace(items[5], current=1)
    store.replace(MISSION, items)
    assert store.current_seq == 5  # the item uploaded with current = 1
    assert store.set_current(8)
    assert not store.set_current(9)
    assert store.current_seq == 8
    generation = store.generation(MISSION)
    with pytest.raises(ValueError, match="INVALID_PARAM5_X"):
        store.replace(MISSION, [wp(0, 3, x=10**9)])
    assert store.items(MISSION) == tuple(items)
    assert store.generation(MISSION) == generation
    with pytest.raises(ValueError, match="INVALID_SEQUENCE"):
        store.replace(MISSION, [wp(1, 3)])
    store.replace(FENCE, fence_plan())
    store.replace(RALLY, rally_plan())
    store.clear(FENCE)
    assert store.items(FENCE) == ()
    assert store.count(RALLY) == 2
    store.clear(MissionType.ALL)
    assert [store.count(t) for t in (MISSION, FENCE, RALLY)] == [0, 0, 0]
    assert store.current_seq == 0
    with pytest.raises(ValueError, match="mission type"):
        store.items(MissionType.ALL)


def test_wire_equal_treats_nan_as_equal() -> None:
    a, b = rtl(), rtl()
    assert a.wire_equal(b)  # `==` compares NaN fields by identity, then by value
    assert not a.wire_equal(rtl(1))
    assert wp(0, 3).latitude_deg == pytest.approx(47.397742)
    assert wp(0, 3).altitude_is_relative
    assert not wp(0, 0).altitude_is_relative
    assert wp(0, 3).has_position
    assert not rtl().has_position


# --- upload and download ----------------------------------------------------------------------------------


@pytest.mark.parametrize("frame", [Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT])
def test_nine_item_upload_then_download_is_field_identical(frame: int) -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    items = mavsdk_mission(frame)
    assert gcs.upload(items) == MissionResult.ACCEPTED
    assert len(bench.mission_changes) == 1
    assert bench.plan_changes == [MISSION]
    assert bench.store.current_seq == 0
    assert all(a.wire_equal(b) for a, b in zip(bench.store.items(MISSION), items, strict=True))
    downloaded = gcs.download()
    assert len(downloaded) == 9
    for got, sent in zip(downloaded, items, strict=True):
        assert_wire_equal(got, sent)
        assert (got.target_system, got.target_component) == (245, 190)
    assert not bench.service.upload_in_progress(MISSION)
    # the download is over after our ACK: a stray request is ignored
    assert gcs.send(gcs.request_int(0)) == []


def test_upload_answers_go_to_the_sender_and_progress_to_everyone() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    replies = gcs.send(gcs.count(1))
    assert gcs.routes == [GCS_ADDRESS]
    replies = gcs.send(gcs.item(rtl()))
    assert ack_type(replies) == MissionResult.ACCEPTED
    current = one(replies, "MISSION_CURRENT")  # the mission changed
    assert (current.seq, current.total, current.mission_state) == (0, 1, MissionState.NOT_STARTED)
    assert gcs.routes[1:] == [GCS_ADDRESS, None]


def test_fence_and_rally_round_trip_without_touching_the_mission() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    mission = mavsdk_mission(Frame.GLOBAL_RELATIVE_ALT)
    assert gcs.upload(mission) == MissionResult.ACCEPTED
    assert gcs.upload(fence_plan(), FENCE) == MissionResult.ACCEPTED
    assert gcs.upload(rally_plan(), RALLY) == MissionResult.ACCEPTED
    assert bench.plan_changes == [MISSION, FENCE, RALLY]
    assert len(bench.mission_changes) == 1
    for got, sent in zip(gcs.download(FENCE), fence_plan(), strict=True):
        assert_wire_equal(got, sent)
    for got, sent in zip(gcs.download(RALLY), rally_plan(), strict=True):
        assert_wire_equal(got, sent)
    for got, sent in zip(gcs.download(MISSION), mission, strict=True):
        assert_wire_equal(got, sent)


def mavsdk_example_geofence() -> list[MissionItem]:
    """What MAVSDK's ``examples/geofence.py`` uploads (MAVSDK 3.10.2 ``geofence_impl.cpp``
    ``assemble_items``: frame GLOBAL_INT, current = 1 on item 0): a 4-vertex inclusion polygon
    ±0.0001° around home, then ``Circle(Point(0, 0), 0, INCLUSION)``, the placeholder circle."""
    vertex = Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION
    corners = [(-1000, -1000), (1000, -1000), (1000, 1000), (-1000, 1000)]
    items = [
        MissionItem(i, Frame.GLOBAL_INT, vertex, int(i == 0), 0, 4.0, 0, 0, 0, LAT0 + d, LON0 + e, 0.0, FENCE)
        for i, (d, e) in enumerate(corners)
    ]
    circle = Command.NAV_FENCE_CIRCLE_INCLUSION
    items.append(MissionItem(4, Frame.GLOBAL_INT, circle, 0, 0, 0.0, 0, 0, 0, 0, 0, 0.0, FENCE))
    return items


def test_the_placeholder_circle_of_mavsdks_geofence_example_is_accepted() -> None:
    """The whole upload used to be refused (INVALID_PARAM1, "circle radius 0.0 m invalid"); PX4
    accepts it. Stored verbatim, it changes nothing else: the mission stays, the store's plans are
    the fence alone, and a negative radius is still refused at the item."""
    bench = make_bench()
    gcs = Gcs(bench)
    mission = mavsdk_mission(Frame.GLOBAL_RELATIVE_ALT)
    assert gcs.upload(mission) == MissionResult.ACCEPTED
    fence = mavsdk_example_geofence()
    assert validate_plan(FENCE, fence) is None
    assert gcs.upload(fence, FENCE) == MissionResult.ACCEPTED
    assert bench.plan_changes == [MISSION, FENCE]
    assert len(bench.store.items(FENCE)) == 5
    for got, sent in zip(gcs.download(FENCE), fence, strict=True):
        assert_wire_equal(got, sent)
    for got, sent in zip(gcs.download(MISSION), mission, strict=True):
        assert_wire_equal(got, sent)
    negative = [*fence[:4], replace(fence[4], param1=-1.0)]
    assert gcs.upload(negative, FENCE) == MissionResult.INVALID_PARAM1
    assert all(a.wire_equal(b) for a, b in zip(bench.store.items(FENCE), fence, strict=True))


def test_fence_with_broken_polygon_is_refused_at_the_end() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    assert gcs.upload(fence_plan(), FENCE) == MissionResult.ACCEPTED
    broken = [replace(item, seq=i) for i, item in enumerate(fence_plan()[1:])]
    assert gcs.upload(broken, FENCE) == MissionResult.INVALID_PARAM1
    assert all(a.wire_equal(b) for a, b in zip(bench.store.items(FENCE), fence_plan(), strict=True))


def test_count_zero_and_clear_all() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    assert gcs.upload(mavsdk_mission(3)) == MissionResult.ACCEPTED
    assert gcs.upload(fence_plan(), FENCE) == MissionResult.ACCEPTED
    assert gcs.upload(rally_plan(), RALLY) == MissionResult.ACCEPTED
    # MISSION_COUNT 0 = clear (guide), for that type only
    assert ack_type(gcs.send(gcs.count(0, RALLY))) == MissionResult.ACCEPTED
    assert bench.store.count(RALLY) == 0
    assert bench.store.count(FENCE) == 4
    # MISSION_CLEAR_ALL per type
    replies = gcs.send(gcs.mav.mission_clear_all_encode(1, 1, MISSION))
    assert ack_type(replies) == MissionResult.ACCEPTED
    assert one(replies, "MISSION_ACK").mission_type == MISSION
    current = one(replies, "MISSION_CURRENT")
    assert (current.total, current.mission_state) == (NO_MISSION_TOTAL, MissionState.NO_MISSION)
    assert bench.store.count(MISSION) == 0
    assert bench.store.count(FENCE) == 4
    assert len(bench.mission_changes) == 2
    # ... and ALL
    assert gcs.upload(rally_plan(), RALLY) == MissionResult.ACCEPTED
    replies = gcs.send(gcs.mav.mission_clear_all_encode(1, 1, MissionType.ALL))
    assert one(replies, "MISSION_ACK").mission_type == MissionType.ALL
    assert [bench.store.count(t) for t in (MISSION, FENCE, RALLY)] == [0, 0, 0]
    assert one(gcs.send(gcs.request_list(FENCE)), "MISSION_COUNT").count == 0
    # an unknown type is INVALID
    assert ack_type(gcs.send(gcs.mav.mission_clear_all_encode(1, 1, 7))) == MissionResult.INVALID
    assert ack_type(gcs.send(gcs.count(3, 7))) == MissionResult.INVALID
    assert ack_type(gcs.send(gcs.request_list(7))) == MissionResult.INVALID


def test_set_current() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    assert gcs.upload(mavsdk_mission(3)) == MissionResult.ACCEPTED
    replies = gcs.send(gcs.mav.mission_set_current_encode(1, 1, 5), now_us=1_000)
    current = one(replies, "MISSION_CURRENT")
    assert (current.seq, current.total, current.mission_state) == (5, 9, MissionState.NOT_STARTED)
    assert bench.store.current_seq == 5
    # the same seq again: MISSION_CURRENT again ("whether or not the mission number changed")
    assert (
        one(gcs.send(gcs.mav.mission_set_current_encode(1, 1, 5), now_us=2_000), "MISSION_CURRENT").seq == 5
    )
    # out of range: STATUSTEXT only, nothing changes
    replies = gcs.send(gcs.mav.mission_set_current_encode(1, 1, 9), now_us=3_000)
    assert [m.get_type() for m in replies] == ["STATUSTEXT"]
    assert "not in list" in replies[0].text
    assert bench.store.current_seq == 5
    # and the next stream message still says 5
    assert bench.service.mission_current(4_000).msg.seq == 5


def test_count_too_large_is_no_space() -> None:
    bench = make_bench(max_items=10)
    gcs = Gcs(bench)
    assert gcs.upload([rtl()]) == MissionResult.ACCEPTED
    for count in (11, 65535):
        replies = gcs.send(gcs.count(count))
        assert ack_type(replies) == MissionResult.NO_SPACE
        assert not bench.service.upload_in_progress(MISSION)
    assert len(bench.store.items(MISSION)) == 1
    assert ack_type(Gcs(make_bench()).send(gcs.count(501))) == MissionResult.NO_SPACE  # default 500


@pytest.mark.parametrize(
    ("bad", "expected"),
    [
        (wp(3, 3, x=900_000_001), MissionResult.INVALID_PARAM5_X),
        (wp(3, 3, y=-1_800_000_001), MissionResult.INVALID_PARAM6_Y),
        (wp(3, 3, z=1e6), MissionResult.INVALID_PARAM7),
        (wp(3, 1), MissionResult.UNSUPPORTED_FRAME),
        (wp(3, 11), MissionResult.UNSUPPORTED_FRAME),
        (cmd(3, 177, 1, 2, 0, 0), MissionResult.UNSUPPORTED),
    ],
)
def test_bad_item_aborts_with_its_code_and_keeps_the_old_mission(bad: MissionItem, expected: int) -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    old = mavsdk_mission(Frame.GLOBAL_RELATIVE_ALT)
    assert gcs.upload(old) == MissionResult.ACCEPTED
    new = mavsdk_mission(Frame.GLOBAL_RELATIVE_ALT_INT)
    new[3] = bad
    gcs.send(gcs.count(len(new)))
    for seq in range(3):
        assert one(gcs.send(gcs.item(new[seq])), "MISSION_REQUEST_INT").seq == seq + 1
    replies = gcs.send(gcs.item(new[3]), now_us=10)
    assert ack_type(replies) == expected
    assert one(replies, "STATUSTEXT").text.startswith("Mission item 3")
    assert not bench.service.upload_in_progress(MISSION)
    assert all(a.wire_equal(b) for a, b in zip(bench.store.items(MISSION), old, strict=True))
    assert len(bench.mission_changes) == 1
    # the upload is over: the next item is a stray
    assert ack_type(gcs.send(gcs.item(new[4]))) == MissionResult.ERROR


def test_wrong_seq_re_requests_the_expected_item() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    items = mavsdk_mission(Frame.GLOBAL_RELATIVE_ALT)
    gcs.send(gcs.count(9))
    gcs.send(gcs.item(items[0]))
    gcs.send(gcs.item(items[1]))
    # item 2 was lost and 3 arrives: 3 is dropped and 2 asked for again at once
    assert one(gcs.send(gcs.item(items[3])), "MISSION_REQUEST_INT").seq == 2
    # a repeat of an item already stored is dropped silently (the request for 2 is out)
    assert gcs.send(gcs.item(items[1])) == []
    for seq in range(2, 9):
        replies = gcs.send(gcs.item(items[seq]))
    assert ack_type(replies) == MissionResult.ACCEPTED
    assert all(a.wire_equal(b) for a, b in zip(bench.store.items(MISSION), items, strict=True))


def test_seq_beyond_count_is_invalid_sequence() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    assert gcs.upload([rtl()]) == MissionResult.ACCEPTED
    gcs.send(gcs.count(2))
    assert ack_type(gcs.send(gcs.item(wp(2, 3)))) == MissionResult.INVALID_SEQUENCE
    assert not bench.service.upload_in_progress(MISSION)
    assert bench.store.count(MISSION) == 1


def test_abandoned_upload_times_out_after_the_retries_and_keeps_the_old_mission() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    old = mavsdk_mission(Frame.GLOBAL_RELATIVE_ALT)
    assert gcs.upload(old) == MissionResult.ACCEPTED
    t = 1_000_000
    gcs.send(gcs.count(9), t)
    gcs.send(gcs.item(old[0]), t)
    gcs.send(gcs.item(old[1]), t)  # then the GCS goes silent
    assert gcs.poll(t + TIMEOUT_US - 1) == []
    for retry in range(1, RETRIES + 1):
        now = t + retry * TIMEOUT_US
        assert gcs.poll(now - 1) == []
        assert one(gcs.poll(now), "MISSION_REQUEST_INT").seq == 2
        assert bench.service.upload_in_progress(MISSION)
    replies = gcs.poll(t + (RETRIES + 1) * TIMEOUT_US)
    assert ack_type(replies) == MissionResult.OPERATION_CANCELLED
    assert "timed out" in one(replies, "STATUSTEXT").text
    assert not bench.service.upload_in_progress(MISSION)
    assert gcs.poll(t + 100 * TIMEOUT_US) == []
    assert all(a.wire_equal(b) for a, b in zip(bench.store.items(MISSION), old, strict=True))
    assert len(bench.mission_changes) == 1
    # within 5 s (safety A6) a new upload works again
    assert (RETRIES + 1) * TIMEOUT_US <= 5_000_000
    assert gcs.upload([rtl()], now_us=t + 7 * TIMEOUT_US) == MissionResult.ACCEPTED


def test_dropped_request_is_sent_again() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    items = mavsdk_mission(Frame.GLOBAL_RELATIVE_ALT_INT)
    assert one(gcs.send(gcs.count(9), 0), "MISSION_REQUEST_INT").seq == 0  # "lost"
    assert one(gcs.poll(TIMEOUT_US), "MISSION_REQUEST_INT").seq == 0
    gcs.send(gcs.item(items[0]), TIMEOUT_US + 10)  # the answer to request 1 resets the retries
    for retry in range(1, RETRIES + 1):  # request 1 is lost `RETRIES` times and survives
        assert one(gcs.poll(TIMEOUT_US + 10 + retry * TIMEOUT_US), "MISSION_REQUEST_INT").seq == 1
    t = TIMEOUT_US + 10 + RETRIES * TIMEOUT_US
    for seq in range(1, 9):
        replies = gcs.send(gcs.item(items[seq]), t)
    assert ack_type(replies) == MissionResult.ACCEPTED


def test_repeated_count_from_the_same_peer_restarts_and_another_peer_is_denied() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    other = Gcs(bench, sysid=255, compid=190, address=OTHER_ADDRESS)
    assert one(gcs.send(gcs.count(9)), "MISSION_REQUEST_INT").seq == 0
    # MAVSDK resends MISSION_COUNT if our request crossed it: just the first request again
    assert one(gcs.send(gcs.count(9)), "MISSION_REQUEST_INT").seq == 0
    gcs.send(gcs.item(mavsdk_mission(3)[0]))
    replies = other.send(other.count(1))
    assert ack_type(replies) == MissionResult.DENIED
    assert (one(replies, "MISSION_ACK").target_system, other.routes[-1]) == (255, OTHER_ADDRESS)
    assert ack_type(other.send(other.mav.mission_clear_all_encode(1, 1, MISSION))) == MissionResult.DENIED
    assert ack_type(other.send(other.item(rtl()))) == MissionResult.ERROR  # no transfer of its own
    # but the other peer may read the (old, empty) plan meanwhile, and other types are free
    assert one(other.send(other.request_list()), "MISSION_COUNT").count == 0
    assert other.upload(rally_plan(), RALLY) == MissionResult.ACCEPTED
    # the same peer starting over with a new count restarts its upload
    assert one(gcs.send(gcs.count(1)), "MISSION_REQUEST_INT").seq == 0
    assert ack_type(gcs.send(gcs.item(rtl()))) == MissionResult.ACCEPTED
    assert bench.store.count(MISSION) == 1


def test_gcs_cancel_ends_the_upload_and_keeps_the_old_mission() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    assert gcs.upload([rtl()]) == MissionResult.ACCEPTED
    gcs.send(gcs.count(9))
    gcs.send(gcs.item(mavsdk_mission(3)[0]))
    assert gcs.send(gcs.ack(MissionResult.OPERATION_CANCELLED)) == []
    assert not bench.service.upload_in_progress(MISSION)
    assert bench.store.items(MISSION)[0].wire_equal(rtl())
    assert gcs.poll(10 * TIMEOUT_US) == []


def test_lost_final_ack_is_repeated_for_the_last_item() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    items = mavsdk_mission(3)
    assert gcs.upload(items) == MissionResult.ACCEPTED
    assert ack_type(gcs.send(gcs.item(items[8]))) == MissionResult.ACCEPTED
    assert len(bench.mission_changes) == 1
    assert ack_type(gcs.send(gcs.item(items[7]))) == MissionResult.ERROR


def test_mission_item_float_and_mission_request_are_served_as_int() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    gcs.send(gcs.count(2))
    float_wp = gcs.mav.mission_item_encode(1, 1, 0, 3, 16, 1, 1, 0, 2, 0, NAN, 47.3977, 8.5456, 12.5)
    assert one(gcs.send(float_wp), "MISSION_REQUEST_INT").seq == 1
    float_speed = gcs.mav.mission_item_encode(1, 1, 1, 2, 178, 0, 1, 1, 5, -1, 0, 0, 0, NAN)
    assert ack_type(gcs.send(float_speed)) == MissionResult.ACCEPTED
    stored = bench.store.items(MISSION)
    assert (stored[0].frame, stored[0].z) == (3, 12.5)
    assert abs(stored[0].x - 473_977_000) <= 20  # float32 degrees resolve ~1e-5 deg here
    assert abs(stored[0].y - 85_456_000) <= 20
    assert (stored[1].x, stored[1].y) == (0, 0)
    # a non-INT MISSION_REQUEST is answered with MISSION_ITEM_INT (guide)
    assert one(gcs.send(gcs.request_list()), "MISSION_COUNT").count == 2
    item = one(gcs.send(gcs.mav.mission_request_encode(1, 1, 0, MISSION)), "MISSION_ITEM_INT")
    assert_wire_equal(item, stored[0])
    # NaN degrees cannot become an INT item
    gcs.send(gcs.count(1))
    nan_wp = gcs.mav.mission_item_encode(1, 1, 0, 3, 16, 1, 1, 0, 2, 0, NAN, NAN, 8.5, 12.5)
    assert ack_type(gcs.send(nan_wp)) == MissionResult.INVALID_PARAM5_X


def test_gcs_that_refuses_int_requests_is_asked_without_int() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    gcs.send(gcs.count(1))
    replies = gcs.send(gcs.ack(MissionResult.UNSUPPORTED))
    assert one(replies, "MISSION_REQUEST").seq == 0
    replies = gcs.send(gcs.mav.mission_item_encode(1, 1, 0, 2, 20, 1, 1, NAN, NAN, NAN, NAN, 0, 0, 0))
    assert ack_type(replies) == MissionResult.ACCEPTED


def test_a_peer_that_turns_to_another_operation_abandons_its_upload() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    assert gcs.upload([rtl()]) == MissionResult.ACCEPTED
    gcs.send(gcs.count(9))
    gcs.send(gcs.item(mavsdk_mission(3)[0]))
    assert one(gcs.send(gcs.request_list()), "MISSION_COUNT").count == 1  # the old plan
    assert not bench.service.upload_in_progress(MISSION)
    # a GCS that refuses both request kinds uses up the retries, then the upload ends
    gcs.send(gcs.count(1))
    kinds = [gcs.send(gcs.ack(MissionResult.UNSUPPORTED))[0].get_type() for _ in range(RETRIES)]
    assert kinds == ["MISSION_REQUEST", "MISSION_REQUEST_INT"] * 2 + ["MISSION_REQUEST"]
    assert gcs.send(gcs.ack(MissionResult.UNSUPPORTED)) == []
    assert not bench.service.upload_in_progress(MISSION)
    assert bench.store.items(MISSION)[0].wire_equal(rtl())


def test_concurrent_downloads_are_bounded() -> None:
    bench = make_bench()
    peers = [Gcs(bench, sysid=100 + k, compid=1, address=("127.0.0.1", 20000 + k)) for k in range(20)]
    assert peers[0].upload([rtl()]) == MissionResult.ACCEPTED
    for gcs in peers:
        assert one(gcs.send(gcs.request_list()), "MISSION_COUNT").count == 1
    # the 16 most recent are served, the oldest were dropped
    assert [bool(gcs.send(gcs.request_int(0))) for gcs in peers] == [False] * 4 + [True] * 16


def test_download_count_resent_until_the_first_request() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    assert gcs.upload(mavsdk_mission(3)) == MissionResult.ACCEPTED
    assert one(gcs.send(gcs.request_list(), 0), "MISSION_COUNT").count == 9
    for retry in range(1, 3):
        assert one(gcs.poll(retry * TIMEOUT_US), "MISSION_COUNT").count == 9
    one(gcs.send(gcs.request_int(0), 3 * TIMEOUT_US), "MISSION_ITEM_INT")
    assert gcs.poll(4 * TIMEOUT_US) == []  # the GCS drives from here
    # repeats and out-of-order requests are served; beyond the count is INVALID_SEQUENCE
    assert one(gcs.send(gcs.request_int(4)), "MISSION_ITEM_INT").seq == 4
    assert one(gcs.send(gcs.request_int(4)), "MISSION_ITEM_INT").seq == 4
    assert ack_type(gcs.send(gcs.request_int(9))) == MissionResult.INVALID_SEQUENCE
    assert gcs.send(gcs.request_int(0)) == []  # over


def test_silent_download_is_forgotten() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    assert gcs.upload([rtl()]) == MissionResult.ACCEPTED
    gcs.send(gcs.request_list(), 0)
    resent = [m for k in range(1, 20) for m in gcs.poll(k * TIMEOUT_US)]
    assert [m.get_type() for m in resent] == ["MISSION_COUNT"] * RETRIES
    assert gcs.send(gcs.request_int(0)) == []


def test_download_is_a_snapshot_while_another_peer_uploads() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    other = Gcs(bench, sysid=255, compid=190, address=OTHER_ADDRESS)
    old = mavsdk_mission(3)
    assert gcs.upload(old) == MissionResult.ACCEPTED
    assert one(gcs.send(gcs.request_list()), "MISSION_COUNT").count == 9
    first = one(gcs.send(gcs.request_int(0)), "MISSION_ITEM_INT")
    assert other.upload([rtl()]) == MissionResult.ACCEPTED
    rest = [one(gcs.send(gcs.request_int(seq)), "MISSION_ITEM_INT") for seq in range(1, 9)]
    for got, sent in zip([first, *rest], old, strict=True):
        assert_wire_equal(got, sent)
    assert one(gcs.send(gcs.request_list()), "MISSION_COUNT").count == 1


def test_messages_for_other_systems_or_components_are_ignored() -> None:
    bench = make_bench()
    gcs = Gcs(bench)
    for target in [(2, 1), (0, 1), (1, 2), (1, 190)]:
        assert gcs.send(gcs.count(1, target=target)) == []
        assert gcs.send(gcs.mav.mission_request_list_encode(*target, MISSION)) == []
        assert gcs.send(gcs.mav.mission_clear_all_encode(*target, MISSION)) == []
        assert gcs.send(gcs.mav.mission_set_current_encode(*target, 0)) == []
        assert gcs.send(gcs.item(rtl(), target=target)) == []
    assert not bench.service.upload_in_progress(MISSION)
    assert one(gcs.send(gcs.count(1, target=(1, 0))), "MISSION_REQUEST_INT").seq == 0  # component 0 = all
    assert gcs.send(gcs.mav.heartbeat_encode(6, 8, 0, 0, 0)) == []


def test_partial_lists_are_unsupported() -> None:
    gcs = Gcs(make_bench())
    assert (
        ack_type(gcs.send(gcs.mav.mission_request_partial_list_encode(1, 1, 0, 3)))
        == MissionResult.UNSUPPORTED
    )
    assert (
        ack_type(gcs.send(gcs.mav.mission_write_partial_list_encode(1, 1, 0, 3))) == MissionResult.UNSUPPORTED
    )


def test_mission_current_stream_item_reached_and_states() -> None:
    bench = make_bench(current_interval_us=1_000_000)
    gcs = Gcs(bench)
    first = one(gcs.poll(0), "MISSION_CURRENT")
    assert (first.seq, first.total, first.mission_state) == (0, NO_MISSION_TOTAL, MissionState.NO_MISSION)
    assert gcs.routes == [None]
    assert gcs.poll(999_999) == []
    assert one(gcs.poll(1_000_000), "MISSION_CURRENT").total == NO_MISSION_TOTAL
    assert gcs.upload(mavsdk_mission(3), now_us=1_500_000) == MissionResult.ACCEPTED
    assert gcs.poll(2_000_000) == []  # the MISSION_CURRENT sent with the ACK restarted the period
    streamed = one(gcs.poll(2_500_000), "MISSION_CURRENT")
    assert (streamed.total, streamed.mission_state) == (9, MissionState.NOT_STARTED)
    # the executor reports progress; the state is remembered for the stream
    bench.store.set_current(5)
    sent = bench.service.mission_current(2_600_000, mission_state=MissionState.ACTIVE, mission_mode=1)
    assert (sent.to, sent.msg.seq, sent.msg.mission_state, sent.msg.mission_mode) == (None, 5, 3, 1)
    streamed = one(gcs.poll(3_600_000), "MISSION_CURRENT")
    assert (streamed.seq, streamed.mission_state, streamed.mission_mode) == (5, MissionState.ACTIVE, 1)
    reached = bench.service.item_reached(4)
    assert reached.to is None
    decoded = gcs.codec.decode_datagram(bench.vehicle.encode(reached.msg))
    assert (decoded[0].get_type(), decoded[0].seq) == ("MISSION_ITEM_REACHED", 4)
    # a new mission resets the state
    assert gcs.upload([rtl()], now_us=3_700_000) == MissionResult.ACCEPTED
    assert one(gcs.poll(4_700_000), "MISSION_CURRENT").mission_state == MissionState.NOT_STARTED


def test_every_refusal_says_why() -> None:
    # the rate of STATUSTEXT is limited on the links (autopilot.mavlink.ratelimit), not here: two
    # refused requests in quick succession both get their reason
    bench = make_bench()
    gcs = Gcs(bench)
    refuse = gcs.mav.mission_set_current_encode(1, 1, 3)
    texts = [m for k in range(20) for m in gcs.send(refuse, k * 1_000)]
    assert len(texts) == 20
    assert all(m.get_type() == "STATUSTEXT" for m in texts)


def test_seeded_fuzz_never_raises_and_keeps_valid_plans() -> None:
    """Random mission-protocol traffic from three peers: no exception, stored plans always valid."""
    rng = random.Random(20240611)
    bench = make_bench(max_items=20)
    peers = [Gcs(bench, sysid=s, compid=190, address=("127.0.0.1", 14550 + s)) for s in (245, 246, 255)]
    floats = [0.0, 1.0, -1.0, NAN, math.inf, -math.inf, 1e38, 3.0, 50.0, 1e-45]
    ints = [0, 1, LAT0, LON0, 900_000_001, -(2**31), 2**31 - 1, 12]
    now = 0
    for _ in range(3000):
        gcs = rng.choice(peers)
        mission_type = rng.choice([0, 0, 1, 2, 3, 255])
        seq = rng.randrange(0, 25)
        kind = rng.randrange(9)
        mav = gcs.mav
        if kind == 0:
            msg = mav.mission_count_encode(1, 1, rng.choice([0, 1, 2, 5, 21, 65535]), mission_type)
        elif kind in (1, 2, 3):
            command = rng.choice([16, 20, 22, 93, 178, 177, 1000, 5001, 5003, 5100, 0, 65535])
            frame = rng.choice([0, 2, 3, 5, 6, 1, 11, 255])
            msg = mav.mission_item_int_encode(
                1, 1, seq, frame, command, rng.choice([0, 1, 2]), 1,
                *(rng.choice(floats) for _ in range(4)), rng.choice(ints), rng.choice(ints),
                rng.choice(floats + [10.0] * 5), mission_type,
            )  # fmt: skip
        elif kind == 4:
            msg = mav.mission_request_list_encode(1, 1, mission_type)
        elif kind == 5:
            msg = mav.mission_request_int_encode(1, 1, seq, mission_type)
        elif kind == 6:
            msg = mav.mission_ack_encode(1, 1, rng.randrange(16), mission_type)
        elif kind == 7:
            msg = mav.mission_set_current_encode(1, 1, seq)
        else:
            msg = mav.mission_clear_all_encode(1, 1, mission_type)
        gcs.send(msg, now)
        now += rng.choice([0, 1000, 100_000, 600_000])
        gcs.poll(now)
        for plan_type in (MISSION, FENCE, RALLY):
            assert validate_plan(plan_type, bench.store.items(plan_type)) is None
        assert 0 <= bench.store.current_seq <= max(0, bench.store.count(MISSION) - 1)
