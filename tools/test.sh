#!/usr/bin/env bash
# Set up, then run every check CI runs: ruff (lint and format), mypy (strict) and the whole test suite.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
bash tools/bootstrap.sh test,bench
bash tools/bootstrap_mavsdk3.sh >/dev/null  # MAVSDK 3.x in its own venv, for the tests of 3.x clients
bash tools/bootstrap_mosquitto.sh >/dev/null  # the Mosquitto 2.0 broker the MQTT tests run (tests/mqtt)
py="$here/.venv/bin/python"
echo "== ruff check"; "$py" -m ruff check .
echo "== ruff format --check"; "$py" -m ruff format --check .
echo "== mypy"; "$py" -m mypy
echo "== pytest"; exec "$py" -m pytest "$@"
