"""Fixtures for the MQTT tests: a real Mosquitto broker per test (see broker.py for why).

The broker is not optional: without it the MQTT tests fail with the command that installs it, rather than
skipping, so a machine or CI run missing the package cannot pass by silently testing nothing.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.mqtt.broker import Mosquitto, MosquittoNotInstalledError


@pytest.fixture
def mosquitto(tmp_path: Path) -> Iterator[Mosquitto]:
    """A started broker with its files in tmp_path/mosquitto; stopped (and its log printed) on teardown.

    The log is printed at teardown so that pytest shows it, under "Captured stdout teardown", only for a
    test that failed.
    """
    try:
        broker = Mosquitto(tmp_path / "mosquitto")
    except MosquittoNotInstalledError as exc:
        pytest.fail(f"the MQTT tests need a real Mosquitto broker: {exc}", pytrace=False)
    try:
        broker.start()
        yield broker
    finally:
        try:
            broker.stop()  # kills it, then raises, if it ignores SIGTERM
        finally:
            print(f"--- mosquitto log ({broker.log_file})")
            print(broker.log_text())
