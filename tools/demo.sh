#!/usr/bin/env bash
# The main job: set up, then fly a short closed-loop flight of both airframes and print a summary.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/tools/bootstrap.sh"
exec "$here/.venv/bin/python" -m sitl.inprocess "$@"
