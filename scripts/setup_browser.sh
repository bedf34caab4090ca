#!/usr/bin/env bash
# Installs what the real-browser tests of the dashboard (tests/ros/test_dashboard.py) need:
# Debian's Chromium and its chromedriver (/usr/bin/chromium, /usr/bin/chromedriver; apt-get,
# as root) and selenium in the ROS venv .venv-ros (made by launch_scripts/setup_ros_env.sh).
# Idempotent: what is already there is left as it is.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${STORK_ROS_VENV:-$PWD/.venv-ros}

if [ ! -x /usr/bin/chromium ] || [ ! -x /usr/bin/chromedriver ]; then
  if [ "$(id -u)" != 0 ]; then
    echo "error: /usr/bin/chromium or /usr/bin/chromedriver is missing and installing them needs root:" >&2
    echo "  sudo apt-get install chromium chromium-driver   (or run this script as root)" >&2
    exit 1
  fi
  echo "installing chromium and chromium-driver (apt-get; a few minutes)"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq chromium chromium-driver >/dev/null  # dpkg's progress; errors go to stderr
fi

PY="$VENV/bin/python"
[ -x "$PY" ] || { echo "error: $PY is missing: run bash launch_scripts/setup_ros_env.sh first" >&2; exit 1; }
if ! "$PY" -c 'import selenium, sys; sys.exit(not (4, 20) <= tuple(map(int, selenium.__version__.split(".")[:2])) < (5,))' >/dev/null 2>&1; then
  "$PY" -m pip install --quiet --disable-pip-version-check 'selenium>=4.20,<5'
fi
echo "browser tests ready: $(/usr/bin/chromium --version 2>/dev/null), selenium $("$PY" -c 'import selenium; print(selenium.__version__)')"
