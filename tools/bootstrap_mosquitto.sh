#!/usr/bin/env bash
# Install the Mosquitto 2.0 broker (Debian's package) and openssl, for the MQTT tests (tests/mqtt/): their
# fixture runs a real broker with its own configuration, password file, ACL and test CA, so the bridge is
# tested against the authentication, ACL, TLS and persistence rules a real deployment enforces, not a mock.
# The tests start their own broker on ephemeral ports; the system service the package may start on 1883 is
# stopped and disabled here so nothing depends on it (or collides with it).
# Idempotent: does nothing when mosquitto, mosquitto_passwd and openssl are already present.
# Usage: bash tools/bootstrap_mosquitto.sh   (prints the mosquitto binary's path on stdout)
set -euo pipefail

find_mosquitto() {
  command -v mosquitto 2>/dev/null || { [ -x /usr/sbin/mosquitto ] && echo /usr/sbin/mosquitto; } || true
}
find_passwd() {
  command -v mosquitto_passwd 2>/dev/null || { [ -x /usr/bin/mosquitto_passwd ] && echo /usr/bin/mosquitto_passwd; } || true
}

mosquitto_bin="$(find_mosquitto)"
if [ -z "$mosquitto_bin" ] || [ -z "$(find_passwd)" ] || ! command -v openssl >/dev/null 2>&1; then
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then
    sudo="sudo"
  fi
  pkgs="mosquitto"
  if ! command -v openssl >/dev/null 2>&1; then
    pkgs="$pkgs openssl"
  fi
  was_running=0
  if pgrep -x mosquitto >/dev/null 2>&1; then
    was_running=1
  fi
  apt_install() {
    # shellcheck disable=SC2086 # the package names are separate words
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $pkgs >&2
  }
  # the package lists may be missing or stale on a fresh machine: update only when the install needs it
  if ! apt_install; then
    $sudo apt-get update >&2
    apt_install
  fi
  # Debian's postinst starts the system broker on port 1883 (where an init system runs it): stop it and
  # keep it from starting again, unless a broker was already running before this install.
  if [ "$was_running" -eq 0 ]; then
    $sudo service mosquitto stop >/dev/null 2>&1 || true
    if command -v systemctl >/dev/null 2>&1; then
      $sudo systemctl disable --now mosquitto >/dev/null 2>&1 || true
    fi
    if command -v update-rc.d >/dev/null 2>&1; then
      $sudo update-rc.d mosquitto disable >/dev/null 2>&1 || true
    fi
    pid_file=/run/mosquitto/mosquitto.pid
    if [ -f "$pid_file" ]; then
      $sudo kill "$(cat "$pid_file")" >/dev/null 2>&1 || true
    fi
  fi
  mosquitto_bin="$(find_mosquitto)"
fi
if [ -z "$mosquitto_bin" ] || [ -z "$(find_passwd)" ] || ! command -v openssl >/dev/null 2>&1; then
  echo "bootstrap_mosquitto: mosquitto, mosquitto_passwd or openssl still missing after the install" >&2
  exit 1
fi
echo "$mosquitto_bin"
