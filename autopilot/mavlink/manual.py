"""Stick input on the wire: MANUAL_CONTROL and RC_CHANNELS_OVERRIDE in, RC_CHANNELS out (sans-I/O).

* **MANUAL_CONTROL** (id 69): ``x`` pitch (+ forward), ``y`` roll (+ right), ``r`` yaw (+ right), each
  −1000…1000, ``z`` throttle 0…1000 on a multicopter (QGroundControl's virtual joystick every 40 ms,
  MAVSDK's ManualControl, which scales its 0…1 throttle by 1000). ``INT16_MAX`` marks an axis
  invalid: a stick axis reads centred, a message without a valid throttle is refused. As PX4's
  ``MavlinkReceiver::handle_message_manual_control``: ``target`` 0 or this system.
* **RC_CHANNELS_OVERRIDE** (id 70, MAVProxy's ``rc``): pulse widths [µs] per channel; 0 releases a
  channel (back to "no override": the stick reads centred) and ``UINT16_MAX`` leaves it as it was.
  ``RC_MAP_ROLL/PITCH/THROTTLE/YAW`` pick the channels and ``RCn_MIN/TRIM/MAX`` calibrate them (PX4's
  ``rc_update``): a stick is ``(pwm − trim) / (max − trim)`` above trim and ``(pwm − trim) / (trim −
  min)`` below, the throttle ``(pwm − min) / (max − min)``. A message in which every mapped channel
  is released or left carries no stick input. A value outside 800…2200 µs is refused.

A refused message is counted (:attr:`ManualControl.rejected <autopilot.nav.manual_input.
ManualControl.rejected>`) and answered with a STATUSTEXT at most once a second by the caller. Every
accepted reading carries the channels' pulse widths that RC_CHANNELS reports (for MANUAL_CONTROL: the
calibration run backwards, PX4's virtual RC).
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.nav.manual_input import ManualInput
from autopilot.param_manual import RC_CALIBRATED_CHANNELS
from autopilot.params import ParamStore

_INVALID_AXIS = 0x7FFF  # INT16_MAX: "this axis is not used"
_RELEASE, _IGNORE = 0, 0xFFFF
_PWM_MIN_US, _PWM_MAX_US = 800, 2200
_OVERRIDE_CHANNELS = 18
_STICKS = ("RC_MAP_PITCH", "RC_MAP_ROLL", "RC_MAP_YAW", "RC_MAP_THROTTLE")


@dataclass(frozen=True, slots=True)
class Refused:
    """A stick message that is not taken, and why (for the STATUSTEXT)."""

    reason: str


def _calibration(params: ParamStore, channel: int) -> tuple[float, float, float]:
    return params.get(f"RC{channel}_MIN"), params.get(f"RC{channel}_TRIM"), params.get(f"RC{channel}_MAX")


def _stick_from_pwm(pwm: float, lo: float, trim: float, hi: float) -> float:
    s = (pwm - trim) / (hi - trim) if pwm >= trim else (pwm - trim) / (trim - lo)
    return min(1.0, max(-1.0, s))


def _pwm_from_stick(s: float, lo: float, trim: float, hi: float) -> int:
    return round(trim + s * (hi - trim) if s >= 0.0 else trim + s * (trim - lo))


def channels_of(
    params: ParamStore, pitch: float, roll: float, yaw: float, throttle: float
) -> tuple[int, ...]:
    """The pulse widths [µs] of channels 1…8 for stick values (unmapped channels at their trim)."""
    out = [round(_calibration(params, n)[1]) for n in range(1, RC_CALIBRATED_CHANNELS + 1)]
    for name, s in zip(_STICKS[:3], (pitch, roll, yaw), strict=True):
        ch = params.get_int(name)
        out[ch - 1] = _pwm_from_stick(s, *_calibration(params, ch))
    ch = params.get_int("RC_MAP_THROTTLE")
    lo, _, hi = _calibration(params, ch)
    out[ch - 1] = round(lo + min(1.0, max(0.0, throttle)) * (hi - lo))
    return tuple(out)


def from_manual_control(
    msg: MAVLinkMessage, system_id: int, params: ParamStore, now_us: int
) -> ManualInput | Refused | None:
    """A MANUAL_CONTROL message as a reading (None: addressed to another system)."""
    if msg.target not in (0, system_id):
        return None
    x, y, z, r = int(msg.x), int(msg.y), int(msg.z), int(msg.r)
    if z == _INVALID_AXIS:
        return Refused("Manual control refused: no throttle (z invalid)")
    axes = [0 if v == _INVALID_AXIS else v for v in (x, y, r)]
    if any(abs(v) > 1000 for v in axes) or not 0 <= z <= 1000:
        return Refused(f"Manual control refused: out of range (x {x} y {y} z {z} r {r})")
    pitch, roll, yaw, throttle = axes[0] / 1000.0, axes[1] / 1000.0, axes[2] / 1000.0, z / 1000.0
    return ManualInput(
        now_us, pitch, roll, yaw, throttle, "MANUAL_CONTROL", channels_of(params, pitch, roll, yaw, throttle)
    )


class OverrideChannels:
    """RC_CHANNELS_OVERRIDE's channel state (``UINT16_MAX`` keeps a channel's previous value)."""

    __slots__ = ("_pwm",)

    def __init__(self) -> None:
        self._pwm: list[int] = [_RELEASE] * _OVERRIDE_CHANNELS

    def update(
        self, msg: MAVLinkMessage, system_id: int, params: ParamStore, now_us: int
    ) -> ManualInput | Refused | None:
        """The reading an override gives (None: another system's, or no mapped channel overridden)."""
        if msg.target_system not in (0, system_id):
            return None
        raw = [int(getattr(msg, f"chan{n}_raw", _IGNORE)) for n in range(1, _OVERRIDE_CHANNELS + 1)]
        bad = [
            (n, v)
            for n, v in enumerate(raw, 1)
            if v not in (_RELEASE, _IGNORE) and not _PWM_MIN_US <= v <= _PWM_MAX_US
        ]
        if bad:
            n, v = bad[0]
            return Refused(f"RC override refused: channel {n} at {v} us (800-2200)")
        pwm = [old if new == _IGNORE else new for old, new in zip(self._pwm, raw, strict=True)]
        self._pwm = pwm
        mapped = [params.get_int(name) for name in _STICKS]
        if all(pwm[ch - 1] == _RELEASE for ch in mapped):
            return None
        cal = [_calibration(params, ch) for ch in mapped]
        sticks = [
            _stick_from_pwm(pwm[ch - 1], *c) if pwm[ch - 1] != _RELEASE else 0.0
            for ch, c in zip(mapped[:3], cal[:3], strict=True)
        ]
        lo, _, hi = cal[3]
        t_pwm = pwm[mapped[3] - 1]
        throttle = 0.5 if t_pwm == _RELEASE else min(1.0, max(0.0, (t_pwm - lo) / (hi - lo)))
        # what RC_CHANNELS shows: channels 1-8, a released one at its trim
        shown = tuple(
            v if v != _RELEASE else round(_calibration(params, n)[1])
            for n, v in enumerate(pwm[:RC_CALIBRATED_CHANNELS], 1)
        )
        return ManualInput(now_us, sticks[0], sticks[1], sticks[2], throttle, "RC_CHANNELS_OVERRIDE", shown)


def rc_channels(
    codec: MavlinkCodec, time_boot_ms: int, reading: ManualInput | None, *, fresh: bool
) -> MAVLinkMessage | None:
    """RC_CHANNELS mirroring the latest reading (None before any); ``rssi`` 254 while ``fresh``, 0
    once lost (255 would be "unknown")."""
    if reading is None:
        return None
    chans = list(reading.channels_us[:_OVERRIDE_CHANNELS])
    count = len(chans)
    chans += [_IGNORE] * (_OVERRIDE_CHANNELS - count)
    return codec.mav.rc_channels_encode(time_boot_ms, count, *chans, 254 if fresh else 0)
