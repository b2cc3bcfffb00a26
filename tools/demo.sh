#!/usr/bin/env bash
# The main job: set up, then fly a MAVSDK survey mission in SITL (plant + autopilot) and print a summary.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/tools/bootstrap.sh"
exec "$here/.venv/bin/sitl" demo "$@"
