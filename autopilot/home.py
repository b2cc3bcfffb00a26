"""The geodetic home of a SITL run from the command line (``--home LAT,LON,ALT``) or from PX4's
``PX4_HOME_LAT`` / ``PX4_HOME_LON`` / ``PX4_HOME_ALT`` environment variables.

Shared by ``sitl plant``, ``sitl run``, ``sitl demo`` (the plant's home: the geodetic origin of its
ENU world) and ``autopilot`` (the estimator's local origin, PX4's ``commander set_ekf_origin`` /
SET_GPS_GLOBAL_ORIGIN). The flag wins over the environment; the three variables are set together or
not at all. Every check raises :class:`HomeError` with a one-line message naming what was wrong.

A home in the southern or western hemisphere starts with a minus sign, which argparse takes for an
option (``--home -33.87,151.21,40`` → "expected one argument"); :func:`join_home_values` rewrites
that spelling into ``--home=-33.87,151.21,40`` before parsing, so both spellings work.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence

LAT_LIMIT_DEG = 90.0
LON_LIMIT_DEG = 180.0
ENV_VARS: tuple[str, str, str] = ("PX4_HOME_LAT", "PX4_HOME_LON", "PX4_HOME_ALT")
"""PX4 SITL's home variables (latitude [deg], longitude [deg], altitude [m AMSL])."""
HOME_OPTIONS: frozenset[str] = frozenset({"--home"})
_NEGATIVE_VALUE = re.compile(r"^-[0-9.]")  # "-33.87,151.21,40", "-.5,…": a value, not an option

Lla = tuple[float, float, float]
"""``(lat [deg], lon [deg], alt [m AMSL])``."""


class HomeError(ValueError):
    """A home that is malformed, out of range or half-given; the message is one line."""


def check_home(lat_deg: float, lon_deg: float, alt_m: float, source: str) -> Lla:
    """``(lat, lon, alt)`` when latitude ∈ [−90, 90], longitude ∈ [−180, 180] and altitude is finite."""
    if not (math.isfinite(lat_deg) and abs(lat_deg) <= LAT_LIMIT_DEG):
        raise HomeError(f"{source}: latitude {lat_deg:g} is outside -90..90 degrees")
    if not (math.isfinite(lon_deg) and abs(lon_deg) <= LON_LIMIT_DEG):
        raise HomeError(f"{source}: longitude {lon_deg:g} is outside -180..180 degrees")
    if not math.isfinite(alt_m):
        raise HomeError(f"{source}: altitude {alt_m:g} is not a finite number of metres")
    return (lat_deg, lon_deg, alt_m)


def parse_home(text: str, option: str = "--home") -> Lla:
    """``LAT,LON,ALT`` (degrees, degrees, metres AMSL) → a checked ``(lat, lon, alt)``."""
    source = f"{option} {text!r}"
    parts = text.split(",")
    if len(parts) != 3:
        raise HomeError(f"{source}: expected LAT,LON,ALT (three numbers, e.g. -33.87,151.21,40)")
    try:
        lat, lon, alt = (float(part) for part in parts)
    except ValueError:
        raise HomeError(f"{source}: LAT, LON and ALT must be numbers (e.g. -33.87,151.21,40)") from None
    return check_home(lat, lon, alt, source)


def home_from_env(environ: Mapping[str, str]) -> Lla | None:
    """The home in ``PX4_HOME_LAT/LON/ALT``, or None when none of them is set (an empty value is unset)."""
    given = {name: environ[name].strip() for name in ENV_VARS if environ.get(name, "").strip()}
    if not given:
        return None
    missing = [name for name in ENV_VARS if name not in given]
    if missing:
        raise HomeError(
            f"{', '.join(given)} set without {', '.join(missing)}: set all three of "
            f"{', '.join(ENV_VARS)} or none"
        )
    values: list[float] = []
    for name in ENV_VARS:
        try:
            values.append(float(given[name]))
        except ValueError:
            raise HomeError(f"{name}={given[name]!r} is not a number") from None
    return check_home(values[0], values[1], values[2], "PX4_HOME_LAT/LON/ALT")


def resolve_home(flag: str | None, environ: Mapping[str, str]) -> Lla | None:
    """The ``--home`` value if given (the environment is then not read), else the environment's."""
    if flag is not None:
        return parse_home(flag)
    return home_from_env(environ)


def format_home(home: Lla) -> str:
    """``LAT,LON,ALT`` that :func:`parse_home` reads back to the same floats (for a child's argv)."""
    return ",".join(repr(float(v)) for v in home)


def join_home_values(argv: Sequence[str], options: frozenset[str] = HOME_OPTIONS) -> list[str]:
    """``[…, "--home", "-33.87,151.21,40", …]`` → ``[…, "--home=-33.87,151.21,40", …]``.

    argparse reads a word that starts with ``-`` (and is not a plain negative number) as an option, so
    a southern or western home given as a separate word is refused. Only a word after one of
    ``options`` that starts with ``-`` and a digit or dot is joined; nothing after ``--`` is touched.
    """
    out: list[str] = []
    index = 0
    while index < len(argv):
        word = argv[index]
        if word == "--":
            out.extend(argv[index:])
            break
        if word in options and index + 1 < len(argv) and _NEGATIVE_VALUE.match(argv[index + 1]):
            out.append(f"{word}={argv[index + 1]}")
            index += 2
            continue
        out.append(word)
        index += 1
    return out
