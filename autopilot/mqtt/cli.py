"""``mavlink-mqtt``: the MAVLink ↔ MQTT bridge process.

    mavlink-mqtt --mavlink udpin://0.0.0.0:14550 --broker mqtt://bridge@127.0.0.1:1883 --rate position=10

Exit status: 0 after Ctrl-C or SIGTERM, 2 for bad options, 3 when the broker refuses the credentials
or its TLS certificate (retrying cannot help).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import signal
import sys
from pathlib import Path

from autopilot.mqtt.core import CoreConfig
from autopilot.mqtt.schema import DEFAULT_RATES_HZ, STREAMS
from autopilot.mqtt.service import Bridge, BrokerTls, FatalBrokerError, leaves
from autopilot.mqtt.urls import PASSWORD_ENV, UrlError, parse_broker_url, parse_mavlink_url

EXIT_USAGE = 2
EXIT_BROKER = 3


def _rates(items: list[str]) -> dict[str, float]:
    rates = dict(DEFAULT_RATES_HZ)
    for item in items:
        stream, sep, value = item.partition("=")
        if not sep or stream not in STREAMS:
            raise UrlError(f"--rate {item!r}: expected STREAM=HZ with STREAM one of {', '.join(STREAMS)}")
        try:
            hz = float(value)
        except ValueError:
            raise UrlError(f"--rate {item!r}: {value!r} is not a number") from None
        if not math.isfinite(hz) or hz < 0:
            raise UrlError(f"--rate {item!r}: the rate must be ≥ 0 Hz (0: every update)")
        rates[stream] = hz
    return rates


def _prefix(text: str) -> str:
    if not text or text.startswith("/") or text.endswith("/") or any(c in text for c in "+#\x00"):
        raise UrlError(f"--prefix {text!r}: a topic prefix without wildcards or leading/trailing '/'")
    return text


def build_parser() -> argparse.ArgumentParser:
    """The command line (also used for the README's option list)."""
    p = argparse.ArgumentParser(prog="mavlink-mqtt", description="Bridge MAVLink vehicles to an MQTT broker.")
    p.add_argument(
        "--mavlink",
        default="udpin://0.0.0.0:14550",
        help="udpin://HOST:PORT (listen, like a ground station) or udpout://HOST:PORT (one vehicle)",
    )
    p.add_argument(
        "--broker",
        default="mqtt://127.0.0.1:1883",
        help="mqtt://[user[:password]@]host[:port] or mqtts://… (TLS)",
    )
    p.add_argument(
        "--password-env",
        default=PASSWORD_ENV,
        help=f"environment variable with the password when the URL has none (default {PASSWORD_ENV})",
    )
    p.add_argument(
        "--ca-file", type=Path, help="CA certificate(s) that sign the broker's certificate (mqtts)"
    )
    p.add_argument("--cert", type=Path, help="client certificate (mqtts)")
    p.add_argument("--key", type=Path, help="client certificate's private key (mqtts)")
    p.add_argument("--prefix", default="mavlink", help="topic prefix P (default mavlink)")
    p.add_argument(
        "--rate",
        action="append",
        default=[],
        metavar="STREAM=HZ",
        help="publish-rate limit of a stream (repeatable; 0: every update)",
    )
    p.add_argument("--qos", type=int, choices=(0, 1), default=1, help="telemetry QoS (commands and acks: 1)")
    p.add_argument("--buffer", type=int, default=200, help="telemetry messages kept per topic while offline")
    p.add_argument("--tunnel", action="store_true", help="raw frames on P/<sysid>/mavlink/{from,to}_vehicle")
    p.add_argument("--system-id", type=int, default=250, help="the bridge's own MAVLink system id")
    p.add_argument("--client-id", help="MQTT client identifier (default: random)")
    p.add_argument(
        "--command-max-age",
        type=float,
        default=5.0,
        help="refuse commands whose ts_ms is older than this [s]",
    )
    p.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    return p


def make_bridge(args: argparse.Namespace) -> Bridge:
    """Check every option and build the bridge; raises UrlError with a one-line reason."""
    mavlink = parse_mavlink_url(args.mavlink)
    broker = parse_broker_url(args.broker, password_env=args.password_env)
    if broker.username and broker.password is None:
        raise UrlError(
            f"--broker names user {broker.username!r} but no password: put it in ${args.password_env}"
        )
    for option, path in (("--ca-file", args.ca_file), ("--cert", args.cert), ("--key", args.key)):
        if path is not None and not path.is_file():
            raise UrlError(f"{option} {path}: no such file")
    if (args.ca_file or args.cert) and not broker.tls:
        raise UrlError("--ca-file/--cert need an mqtts:// broker URL")
    if not 1 <= args.buffer <= 100_000:
        raise UrlError(f"--buffer {args.buffer}: expected 1..100000")
    if not 1 <= args.system_id <= 255:
        raise UrlError(f"--system-id {args.system_id}: expected 1..255")
    if not (math.isfinite(args.command_max_age) and args.command_max_age > 0):
        raise UrlError(f"--command-max-age {args.command_max_age}: expected a positive number of seconds")
    config = CoreConfig(
        prefix=_prefix(args.prefix),
        rates_hz=_rates(args.rate),
        telemetry_qos=args.qos,
        capacity=args.buffer,
        tunnel=args.tunnel,
        system_id=args.system_id,
        command_max_age_s=args.command_max_age,
    )
    return Bridge(mavlink, broker, config, BrokerTls(args.ca_file, args.cert, args.key), args.client_id)


async def _main(bridge: Bridge) -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    await bridge.run(stop)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``mavlink-mqtt`` console script."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        bridge = make_bridge(args)
    except UrlError as e:
        print(f"mavlink-mqtt: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    try:
        asyncio.run(_main(bridge))
    except (FatalBrokerError, OSError) as e:
        print(f"mavlink-mqtt: error: {e}", file=sys.stderr)
        return EXIT_BROKER if isinstance(e, FatalBrokerError) else EXIT_USAGE
    except BaseExceptionGroup as group:
        first = leaves(group)[0]
        if isinstance(first, FatalBrokerError | OSError):
            print(f"mavlink-mqtt: error: {first}", file=sys.stderr)
            return EXIT_BROKER if isinstance(first, FatalBrokerError) else EXIT_USAGE
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
