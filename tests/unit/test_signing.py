"""MAVLink 2 signing on the real pymavlink codec (matrix group C, the parts without a process)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.signing import Signing, SigningKeyError, load_key, save_key, wall_timestamp

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))


def vehicle(key: bytes | None = KEY, key_file: Path | None = None) -> tuple[MavlinkCodec, Signing]:
    codec = MavlinkCodec(1, 1)
    signing = Signing(key_file)
    signing.attach(codec.mav)
    if key is not None:
        signing.set_key(key)
    return codec, signing


def gcs(key: bytes | None = KEY, link_id: int = 0, timestamp: int | None = None) -> MavlinkCodec:
    codec = MavlinkCodec(255, 190)
    s = codec.mav.signing
    if key is not None:
        s.secret_key, s.sign_outgoing, s.link_id = key, True, link_id
        s.timestamp = wall_timestamp() if timestamp is None else timestamp
    return codec


def arm(codec: MavlinkCodec) -> bytes:
    return codec.encode(codec.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))


def heartbeat(codec: MavlinkCodec) -> bytes:
    return codec.encode(codec.mav.heartbeat_encode(m2.MAV_TYPE_GCS, m2.MAV_AUTOPILOT_INVALID, 0, 0, 0))


def test_signed_frames_pass_and_are_marked_signed() -> None:
    v, _ = vehicle()
    g = gcs()
    msgs = v.decode_datagram(arm(g))
    assert [m.get_type() for m in msgs] == ["COMMAND_LONG"]
    assert msgs[0]._signed


def test_unsigned_and_wrong_key_frames_are_rejected_and_counted() -> None:
    """C1: unsigned or wrongly keyed ARM, SET_MODE, TERMINATION, PARAM_SET, setpoints, mission, setup."""
    v, signing = vehicle()
    for key in (None, OTHER):
        g = gcs(key)
        mav = g.mav
        frames = [
            arm(g),
            g.encode(mav.command_long_encode(1, 1, m2.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0)),
            g.encode(mav.command_long_encode(1, 1, m2.MAV_CMD_DO_FLIGHTTERMINATION, 0, 1, 0, 0, 0, 0, 0, 0)),
            g.encode(mav.param_set_encode(1, 1, b"MPC_XY_CRUISE", 9.0, m2.MAV_PARAM_TYPE_REAL32)),
            g.encode(
                mav.set_position_target_local_ned_encode(
                    0, 1, 1, 1, 0b110111111000, 0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0
                )
            ),
            g.encode(mav.mission_count_encode(1, 1, 3, 0)),
            g.encode(mav.setup_signing_encode(1, 1, list(OTHER), 0)),
        ]
        for _ in range(100):
            for f in frames:
                assert v.decode_datagram(f) == []
    assert signing.counters.unsigned == 100 * 7
    assert signing.counters.bad_signature == 100 * 7


def test_replays_are_rejected_on_the_same_and_another_link_id() -> None:
    """C2: a captured signed ARM replayed, and with its link id byte changed."""
    v, _ = vehicle()
    g = gcs()
    frame = arm(g)
    assert len(v.decode_datagram(frame)) == 1
    assert v.decode_datagram(frame) == []  # same stream, same timestamp
    moved = bytearray(frame)
    moved[-13] ^= 1  # link id: the signature covers it
    assert v.decode_datagram(bytes(moved)) == []


def test_a_forged_future_timestamp_does_not_lock_the_ground_station_out() -> None:
    """C3: a bad signature with the GCS's stream and timestamp +1e9: the genuine stream still passes, 10/10.
    The same against pymavlink's own check locks it out (why the check is replaced)."""
    g = gcs()
    forged = bytearray(arm(gcs(OTHER, timestamp=wall_timestamp() + 10**9)))
    genuine = [heartbeat(g) for _ in range(2)] + [arm(g) for _ in range(10)]
    v, _ = vehicle()
    assert v.decode_datagram(genuine[0]) != []
    v.decode_datagram(bytes(forged))
    accepted = sum(1 for f in genuine[2:] if v.decode_datagram(f))
    assert accepted == 10
    plain = MavlinkCodec(1, 1)
    plain.mav.signing.secret_key, plain.mav.signing.timestamp = KEY, wall_timestamp()
    plain.mav.signing.allow_unsigned_callback = lambda _m, _i: False
    plain.decode_datagram(genuine[1])
    plain.decode_datagram(bytes(forged))
    assert sum(1 for f in genuine[2:] if plain.decode_datagram(f)) == 0  # pymavlink 2.4.x as measured


def test_unsigned_heartbeat_is_let_in_for_discovery_marked_unsigned() -> None:
    """C4: the allow-list passes an unsigned HEARTBEAT, but as unsigned (it keeps no link alive)."""
    v, signing = vehicle()
    msgs = v.decode_datagram(heartbeat(gcs(None)))
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
    assert not msgs[0]._signed
    assert signing.counters.unsigned == 0


def test_mavlink1_is_rejected_while_signing_is_on() -> None:
    """C7: MAVLink 1 frames cannot be signed: a downgrade attempt, dropped (HEARTBEAT too)."""
    v, _ = vehicle()
    v1 = mavlink1.MAVLink(None, srcSystem=255, srcComponent=190)
    for msg in (
        v1.heartbeat_encode(m2.MAV_TYPE_GCS, 0, 0, 0, 0),
        v1.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
    ):
        assert v.decode_datagram(bytes(msg.pack(v1))) == []
    _, off = vehicle(None)
    assert not off.active


def test_outgoing_frames_are_signed_and_all_zero_key_turns_signing_off() -> None:
    v, signing = vehicle()
    frame = heartbeat(v)
    assert frame[2] & 0x01 and len(frame) == 10 + frame[1] + 2 + 13
    receiver = gcs()
    receiver.mav.signing.allow_unsigned_callback = lambda _m, _i: False
    assert receiver.decode_datagram(frame)[0]._signed
    signing.set_key(bytes(32))
    assert not signing.active
    assert not heartbeat(v)[2] & 0x01
    assert len(v.decode_datagram(arm(gcs(None)))) == 1


def test_key_file_mode_and_length_are_checked(tmp_path: Path) -> None:
    path = tmp_path / "key"
    save_key(path, KEY)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert load_key(path) == KEY
    os.chmod(path, 0o644)
    with pytest.raises(SigningKeyError, match="others may read it"):
        load_key(path)
    path.write_bytes(b"short")
    os.chmod(path, 0o600)
    with pytest.raises(SigningKeyError, match="5 bytes"):
        load_key(path)
    with pytest.raises(SigningKeyError, match="No such file"):
        load_key(tmp_path / "missing")


def test_timestamp_after_restart_is_above_the_stored_one_and_the_wall_clock(tmp_path: Path) -> None:
    """C6: the stored timestamp is kept across a restart; the outgoing one starts above both."""
    path = tmp_path / "key"
    v, signing = vehicle(KEY, path)
    future = wall_timestamp() + 10**8  # a stream timestamp ahead of the wall clock, from a GCS
    assert v.decode_datagram(arm(gcs(timestamp=future)))
    signing.refresh()
    signing._store_timestamp()
    stored = int(path.with_name("key.timestamp").read_text())
    assert stored >= future
    v2, again = vehicle(None, path)  # restart: the key comes from the file
    assert again.active and again.key == KEY
    frame = heartbeat(v2)
    tlow, thigh = int.from_bytes(frame[-12:-8], "little"), int.from_bytes(frame[-8:-6], "little")
    sent = tlow + (thigh << 32)
    assert sent > stored
    assert sent >= wall_timestamp() - 100


# --- SETUP_SIGNING and the data link, through the vehicle service -----------------------------------------


def test_setup_signing_rules_and_only_signed_heartbeats_keep_the_link() -> None:
    """C5 and C4 on the vehicle service: armed, insecure link, then the key; unsigned frames are then
    dropped by the codec, an unsigned HEARTBEAT passes for discovery but keeps no link alive; a change
    or an all-zero key needs the current key."""
    from tests.unit.vehicle_bench import GCS, VehicleBench, texts  # noqa: PLC0415 - bench for this group

    bench = VehicleBench()
    signing = Signing()
    signing.attach(bench.vehicle.mav)
    bench.service.signing = signing

    def setup(key: bytes) -> list[str]:
        return texts(bench.send(bench.gcs.mav.setup_signing_encode(1, 1, list(key), 0)))

    assert setup(KEY) == ["Signing setup refused: link not marked secure"]
    bench.service.link_secure = True
    bench.ready()
    assert texts(bench.long(400, 1)) == []
    assert bench.nav.armed
    assert setup(KEY) == ["Signing setup refused while armed"]
    bench.long(400, 0)
    assert setup(KEY) == ["Signing enabled"]
    assert signing.active and signing.key == KEY
    # from now on the GCS must sign; an unsigned SETUP_SIGNING (a takeover) never reaches the service
    unsigned = MavlinkCodec(255, 190)
    assert (
        bench.vehicle.decode_datagram(
            unsigned.encode(unsigned.mav.setup_signing_encode(1, 1, list(OTHER), 0))
        )
        == []
    )
    commander = bench.nav.commander
    before = commander.gcs_last_us
    (hb,) = bench.vehicle.decode_datagram(heartbeat(unsigned))
    bench.service.handle(hb, GCS, bench.wall_us)
    assert commander.gcs_last_us == before  # unsigned: discovery only
    s = bench.gcs.mav.signing
    s.secret_key, s.sign_outgoing, s.timestamp = KEY, True, wall_timestamp()
    s.allow_unsigned_callback = lambda _mav, _id: True  # the GCS reads the unsigned answer to "off"
    (hb,) = bench.vehicle.decode_datagram(heartbeat(bench.gcs))
    bench.service.handle(hb, GCS, bench.wall_us)
    assert commander.gcs_last_us is not None and commander.gcs_last_us != before
    assert setup(bytes(32)) == ["Signing disabled"]
    assert not signing.active


# --- the command line: keys, secure links, binding (C5, C8) ------------------------------------------------


def _config(*argv: str) -> object:
    from autopilot.cli import build_parser, config_from_args  # noqa: PLC0415 - the CLI for this group

    return config_from_args(build_parser().parse_args(list(argv)), environ={})


def test_cli_binds_loopback_by_default_and_warns_or_refuses_elsewhere_without_a_key(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from autopilot.cli import CliError  # noqa: PLC0415

    config = _config()
    assert all(link.bind[0] == "127.0.0.1" for link in config.links)  # type: ignore[attr-defined]
    with caplog.at_level("WARNING", logger="autopilot"):
        _config("--bind", "0.0.0.0")
    assert "without MAVLink signing" in caplog.text
    with pytest.raises(CliError, match="without a signing key"):
        _config("--bind", "0.0.0.0", "--require-signing")
    key = tmp_path / "key"
    save_key(key, KEY)
    caplog.clear()
    with caplog.at_level("WARNING", logger="autopilot"):
        keyed = _config("--bind", "0.0.0.0", "--require-signing", "--signing-key", str(key))
    assert "without MAVLink signing" not in caplog.text
    assert keyed.signing_key == key  # type: ignore[attr-defined]
    os.chmod(key, 0o644)
    with pytest.raises(CliError, match="others may read it"):
        _config("--signing-key", str(key))
    with pytest.raises(CliError, match="no such link"):
        _config("--secure-link", "radio")
    with pytest.raises(CliError, match="not an IP address"):
        _config("--bind", "localhost")
    secure = _config("--secure-link", "gcs")
    assert [link.secure for link in secure.links] == [True, False]  # type: ignore[attr-defined]


def test_a_setup_signing_frame_never_reaches_the_tlog(tmp_path: Path) -> None:
    """C5: the key travels in SETUP_SIGNING; the link's tlog keeps every other datagram but that one."""
    from autopilot.mavlink.link import LinkConfig, MavlinkUdpLink  # noqa: PLC0415

    tlog = tmp_path / "gcs.tlog"
    seen: list[str] = []
    link = MavlinkUdpLink(
        LinkConfig("gcs", ("127.0.0.1", 0), (), tlog),
        MavlinkCodec(1, 1),
        lambda m, a, l: seen.append(m.get_type()),
    )
    g = gcs(None)
    link.on_datagram(heartbeat(g), ("127.0.0.1", 14550))
    link.on_datagram(g.encode(g.mav.setup_signing_encode(1, 1, list(KEY), 0)), ("127.0.0.1", 14550))
    link.close()
    assert seen == ["HEARTBEAT", "SETUP_SIGNING"]
    data = tlog.read_bytes()
    assert KEY not in data
    assert len(data) == 8 + len(heartbeat(gcs(None)))  # one record: 8-byte timestamp + the heartbeat
