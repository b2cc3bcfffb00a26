#!/usr/bin/env bash
# Create (or reuse) .venv-mavsdk3: MAVSDK-Python 3.x (the gRPC wrapper with its bundled mavsdk_server),
# the generation MAVSDK-Python's official examples import (`from mavsdk import System`). The project
# itself uses MAVSDK 4.x (.venv); the two cannot share a venv (both install the `mavsdk` package).
# Used by the MAVSDK 3.x tests (tests/sitl/test_mavsdk_examples.py) and tools/run_mavsdk_examples.py.
# Usage: bash tools/bootstrap_mavsdk3.sh   (prints the venv's python on stdout)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# The newest 3.x release on PyPI (3.17.4 bundles mavsdk_server v3.17.4); 3.10.2 behaves the same here.
version="3.17.4"
# what some official examples import besides mavsdk (upload_params, offboard_from_csv: anyio;
# camera_params: aioconsole; rtk_base_ublox: pyserial; logfile_download: tqdm)
extras="anyio aioconsole tqdm pyserial"
py="${PYTHON:-python3}"
venv="${MAVSDK3_VENV:-$here/.venv-mavsdk3}"
stamp="$venv/.installed-mavsdk-$version-extras"
if [ ! -f "$stamp" ]; then
  if [ ! -x "$venv/bin/python" ]; then
    "$py" -m venv "$venv" >&2
  fi
  # shellcheck disable=SC2086 # the extras are separate words
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "mavsdk==$version" $extras >&2
  touch "$stamp"
fi
echo "$venv/bin/python"
