"""The bridge's two addresses: a MAVSDK-style MAVLink URL and an MQTT broker URL.

``udpin://HOST:PORT`` binds that address and answers whoever sends to it (a ground station's 14550
sees a whole fleet); ``udpout://HOST:PORT`` sends to one vehicle's port from an ephemeral one (MAVSDK's
spelling, so users can paste what they already use). ``mqtt://[user[:password]@]host[:port]`` and
``mqtts://…`` (TLS) name the broker; a password left out of the URL is read from an environment
variable, so it never has to appear in ``ps`` output or shell history.
"""

from __future__ import annotations

import os
import urllib.parse
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

PASSWORD_ENV = "MAVLINK_MQTT_PASSWORD"
"""Environment variable read for the broker password when the URL names a user but no password."""

MQTT_PORT = 1883
MQTTS_PORT = 8883


class UrlError(ValueError):
    """A URL the bridge cannot use; the message names the option and what was expected."""


@dataclass(frozen=True, slots=True)
class MavlinkUrl:
    """Where the bridge speaks MAVLink.

    Attributes:
        mode: ``udpin`` (bind and listen) or ``udpout`` (send to one endpoint).
        host: IPv4 address or name to bind (udpin) or send to (udpout).
        port: UDP port.
    """

    mode: Literal["udpin", "udpout"]
    host: str
    port: int


@dataclass(frozen=True, slots=True)
class BrokerUrl:
    """The MQTT broker and the credentials to present.

    Attributes:
        tls: True for ``mqtts://``.
        host: broker host name or address.
        port: TCP port (1883 / 8883 when the URL gives none).
        username: user name, or None for an anonymous connection.
        password: password, or None.
    """

    tls: bool
    host: str
    port: int
    username: str | None = None
    password: str | None = None

    def redacted(self) -> str:
        """The URL for logs and the manifest: never the password."""
        user = f"{self.username}@" if self.username else ""
        return f"{'mqtts' if self.tls else 'mqtt'}://{user}{self.host}:{self.port}"


def _port(text: str | None, default: int | None, option: str, url: str) -> int:
    if text is None or text == "":
        if default is None:
            raise UrlError(f"{option} {url!r}: a port is required (e.g. :14550)")
        return default
    try:
        port = int(text)
    except ValueError:
        raise UrlError(f"{option} {url!r}: port {text!r} is not an integer") from None
    if not 0 < port < 65536:
        raise UrlError(f"{option} {url!r}: port {port} out of range 1..65535")
    return port


def _split_host_port(rest: str) -> tuple[str, str | None]:
    host, sep, port = rest.rpartition(":")
    if not sep:
        return rest, None
    return host, port


def parse_mavlink_url(url: str, option: str = "--mavlink") -> MavlinkUrl:
    """``udpin://HOST:PORT`` or ``udpout://HOST:PORT`` (``udp://`` is MAVSDK's older udpin)."""
    scheme, sep, rest = url.partition("://")
    if not sep:
        raise UrlError(f"{option} {url!r}: expected udpin://HOST:PORT or udpout://HOST:PORT")
    scheme = scheme.lower()
    if scheme == "udp":
        scheme = "udpin"
    if scheme not in ("udpin", "udpout"):
        raise UrlError(
            f"{option} {url!r}: scheme {scheme!r} is not udpin or udpout (serial and tcp are not supported)"
        )
    host, port_text = _split_host_port(rest.rstrip("/"))
    if not host:
        host = "0.0.0.0" if scheme == "udpin" else ""
    if not host:
        raise UrlError(f"{option} {url!r}: udpout needs a host")
    mode: Literal["udpin", "udpout"] = "udpin" if scheme == "udpin" else "udpout"
    return MavlinkUrl(mode, host, _port(port_text, None, option, url))


def parse_broker_url(
    url: str, env: Mapping[str, str] | None = None, password_env: str = PASSWORD_ENV, option: str = "--broker"
) -> BrokerUrl:
    """``mqtt://[user[:password]@]host[:port]`` or ``mqtts://…``.

    Args:
        url: the URL as typed.
        env: environment to read ``password_env`` from (``os.environ`` when None).
        password_env: variable holding the password when the URL has a user and no password.
        option: option name for error messages.
    """
    parts = urllib.parse.urlsplit(url)
    scheme = parts.scheme.lower()
    if scheme not in ("mqtt", "mqtts"):
        raise UrlError(f"{option} {_mask(url)!r}: expected mqtt://[user:password@]host[:port] or mqtts://…")
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise UrlError(f"{option} {_mask(url)!r}: a broker URL has no path, query or fragment")
    host = parts.hostname
    if not host:
        raise UrlError(f"{option} {_mask(url)!r}: no host")
    tls = scheme == "mqtts"
    try:
        port_text = None if parts.port is None else str(parts.port)
    except ValueError as e:
        raise UrlError(f"{option} {_mask(url)!r}: {e}") from None
    port = _port(port_text, MQTTS_PORT if tls else MQTT_PORT, option, _mask(url))
    username = urllib.parse.unquote(parts.username) if parts.username else None
    password = urllib.parse.unquote(parts.password) if parts.password is not None else None
    if username is not None and password is None:
        source = os.environ if env is None else env
        password = source.get(password_env)
    return BrokerUrl(tls, host, port, username, password)


def _mask(url: str) -> str:
    """``url`` with any password replaced by ``***``, for error messages."""
    scheme, sep, rest = url.partition("://")
    userinfo, at, hostpart = rest.rpartition("@")
    if not at or ":" not in userinfo:
        return url
    user = userinfo.split(":", 1)[0]
    return f"{scheme}{sep}{user}:***@{hostpart}"
