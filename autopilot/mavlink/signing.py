"""MAVLink 2 message signing for the ground links (``safety-and-security.md`` §2.1-2.2).

With a key set (``--signing-key FILE``, or the first SETUP_SIGNING over a link marked secure), every
frame on every ground link is signed going out, and coming in is accepted only when correctly signed,
except the discovery allow-list PX4 keeps (HEARTBEAT, RADIO_STATUS, ADSB_VEHICLE, COLLISION); a
MAVLink 1 frame, which cannot be signed, is dropped (CVE-2020-10283, the downgrade). The simulator link
is not signed (PX4's is not either).

pymavlink's own ``check_signature`` records a stream's timestamp *before* it compares the signature,
so a single forged frame with a far-future timestamp locks the genuine ground station out (§2.2 of the
notes). :func:`checked_signature` replaces it on each codec: the signature first, then the replay
check, and only a verified frame moves the stream's timestamp (as the C library does).

Timestamps are MAVLink's: units of 10 µs since 2015-01-01 00:00 UTC. The outgoing timestamp never
falls behind the wall clock (:meth:`Signing.refresh`), starts at boot above the stored one, and is
stored at least once a minute next to the key (``FILE.timestamp``), so a reboot cannot replay.

The key is never a parameter, never logged (the tlog skips SETUP_SIGNING frames), never sent.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import logging
import os
import struct
import tempfile
import time
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as m2

log = logging.getLogger("autopilot")

KEY_LEN = 32
EPOCH_2015_S = 1420070400
TIMESTAMP_HZ = 100_000  # MAVLink signing timestamp units per second (10 µs)
NEW_STREAM_WINDOW = 6_000_000  # a new stream may be one minute behind our timestamp
STORE_PERIOD_S = 60.0
ALLOWED_UNSIGNED = frozenset(
    {
        m2.MAVLINK_MSG_ID_HEARTBEAT,
        m2.MAVLINK_MSG_ID_RADIO_STATUS,
        m2.MAVLINK_MSG_ID_ADSB_VEHICLE,
        m2.MAVLINK_MSG_ID_COLLISION,
    }
)
"""What PX4 accepts unsigned while signing is on (discovery); an unsigned HEARTBEAT still does not keep
the data link alive (the vehicle service checks ``msg._signed``)."""


class SigningKeyError(ValueError):
    """A key file that cannot be used; the message says why."""


def wall_timestamp(now_s: float | None = None) -> int:
    """MAVLink signing timestamp of wall time ``now_s`` (None: now)."""
    t = time.time() if now_s is None else now_s
    return max(0, int((t - EPOCH_2015_S) * TIMESTAMP_HZ))


def load_key(path: Path) -> bytes:
    """The 32-byte key of ``path``; refused unless only its owner may read it (mode 0600 or 0400).

    Raises:
        SigningKeyError: missing, unreadable, readable by others, or not 32 bytes.
    """
    try:
        mode = path.stat().st_mode & 0o777
        data = path.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"signing key {path}: {exc.strerror or exc}") from None
    if mode & 0o077:
        raise SigningKeyError(f"signing key {path}: mode {mode:o}, others may read it (chmod 600)")
    if len(data) != KEY_LEN:
        raise SigningKeyError(f"signing key {path}: {len(data)} bytes, a key is {KEY_LEN}")
    return data


def save_key(path: Path, key: bytes | None) -> None:
    """Write ``key`` to ``path`` with mode 0600, atomically (None removes the file)."""
    if key is None:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        return
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".key-")
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, key)
        os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


_SIGN_TAIL = struct.Struct("<IH")  # the 48-bit timestamp as low 32 + high 16 bits


def checked_signature(self: Any, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """pymavlink's ``check_signature`` with the order fixed: verify, then the replay check, then record."""
    signing = self.signing
    expected = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
    if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
        return False  # a forged or damaged frame moves no timestamp
    tlow, thigh = _SIGN_TAIL.unpack(bytes(msgbuf[-12:-6]))
    timestamp = tlow + (thigh << 32)
    key = (msgbuf[-13], src_system, src_component)
    last = signing.stream_timestamps.get(key)
    if last is not None and timestamp <= last:
        return False  # a replay
    if last is None and timestamp + NEW_STREAM_WINDOW < signing.timestamp:
        return False  # a new stream from more than a minute ago
    signing.stream_timestamps[key] = timestamp
    signing.timestamp = max(signing.timestamp, timestamp)
    return True


@dataclass(slots=True)
class SigningCounters:
    """Frames refused by the signing layer, by kind."""

    unsigned: int = 0
    bad_signature: int = 0


class Signing:
    """The signing state shared by the ground links of one vehicle.

    Args:
        key_file: where the key lives (None: no file; a key set over MAVLink is then not kept).
        link_id: our outgoing link id.
    """

    def __init__(self, key_file: Path | None = None, link_id: int = 0) -> None:
        self.key_file = key_file
        self.link_id = link_id
        self.key: bytes | None = None
        self.counters = SigningCounters()
        self._streams: dict[tuple[int, int, int], int] = {}
        self._codecs: list[Any] = []  # the pymavlink MAVLink objects of the links
        self._timestamp = wall_timestamp()
        self._stored_at_s = 0.0
        self._bad_pending = False  # the last signature check failed (pymavlink asks the callback next)
        if key_file is not None and key_file.exists():
            self.key = load_key(key_file)
            self._timestamp = max(self._timestamp, self._stored_timestamp() + 1)

    @property
    def active(self) -> bool:
        """A key is set: frames are signed and checked."""
        return self.key is not None

    def attach(self, mav: Any) -> None:
        """Put a link's pymavlink ``MAVLink`` object under this signing state."""

        def check(mav_self: Any, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
            ok = checked_signature(mav_self, msgbuf, src_system, src_component)
            self._bad_pending = not ok
            return ok

        mav.check_signature = types.MethodType(check, mav)
        mav.signing.allow_unsigned_callback = self._allow_unsigned
        mav.signing.stream_timestamps = self._streams
        self._codecs.append(mav)
        self._apply(mav)

    def set_key(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """A new key (None or all zeros: signing off), kept in :attr:`key_file` when there is one."""
        if key is not None and not any(key):
            key = None
        self.key = key
        self._timestamp = max(self._timestamp, initial_timestamp, wall_timestamp())
        self._streams.clear()
        for mav in self._codecs:
            self._apply(mav)
        if self.key_file is not None:
            save_key(self.key_file, key)
            self._store_timestamp()

    def refresh(self, now_s: float | None = None) -> None:
        """Keep the outgoing timestamp at or above the wall clock; store it once a minute."""
        wall = wall_timestamp(now_s)
        for mav in self._codecs:
            mav.signing.timestamp = max(mav.signing.timestamp, wall)
        mono = time.monotonic()
        if self.active and self.key_file is not None and mono - self._stored_at_s >= STORE_PERIOD_S:
            self._store_timestamp()

    def _apply(self, mav: Any) -> None:
        s = mav.signing
        s.secret_key = self.key
        s.sign_outgoing = self.key is not None
        s.link_id = self.link_id
        s.timestamp = max(s.timestamp, self._timestamp)

    def _allow_unsigned(self, _mav: Any, msg_id: int) -> bool:
        """pymavlink asks for every frame that is unsigned or badly signed (then right after the check)."""
        bad, self._bad_pending = self._bad_pending, False
        if msg_id in ALLOWED_UNSIGNED:
            return True
        if bad:
            self.counters.bad_signature += 1
        else:
            self.counters.unsigned += 1
        return False

    def _timestamp_file(self) -> Path | None:
        return None if self.key_file is None else self.key_file.with_name(self.key_file.name + ".timestamp")

    def _stored_timestamp(self) -> int:
        path = self._timestamp_file()
        try:
            return int(path.read_text(encoding="ascii")) if path is not None else 0
        except (OSError, ValueError):
            return 0

    def _store_timestamp(self) -> None:
        path = self._timestamp_file()
        if path is None:
            return
        newest = max([self._timestamp, *(m.signing.timestamp for m in self._codecs)])
        try:
            path.write_text(str(newest), encoding="ascii")
        except OSError as exc:
            log.warning("signing timestamp not stored: %s", exc)
        self._stored_at_s = time.monotonic()
