#!/usr/bin/env bash
# Create (or reuse) the project's virtual environment in .venv and install the project into it.
# Usage: source tools/bootstrap.sh [extras]   e.g. "test"
# Needs only Python >= 3.11 with venv and pip; everything else comes from the project's own files.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="${PYTHON:-python3}"
if ! "$py" -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
  echo "error: $py is $("$py" --version 2>&1); Python 3.11 or newer is required" >&2
  exit 2
fi
venv="$here/.venv"
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
extras="${1:-}"
spec="$here"
if [ -n "$extras" ]; then spec="$here[$extras]"; fi
# Reinstall only when pyproject.toml changed since the last install.
stamp="$venv/.installed-$(sha1sum "$here/pyproject.toml" | cut -c1-12)-${extras:-base}"
if [ ! -f "$stamp" ]; then
  "$venv/bin/python" -m pip install --quiet --upgrade pip
  "$venv/bin/python" -m pip install --quiet -e "$spec"
  touch "$stamp"
fi
