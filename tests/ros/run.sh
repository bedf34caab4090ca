#!/usr/bin/env bash
# Runs the rclpy end-to-end tests of tests/ros inside a loopback-only network namespace (DDS
# never leaves loopback), against the stork binary ($STORK_BIN, default target/debug/stork).
# Needs the ROS venv of launch_scripts/setup_ros_env.sh.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
VENV=${STORK_ROS_VENV:-$ROOT/.venv-ros}
BUILD=${STORK_ROS_BUILD:-$ROOT/target/ros}
[ -f "$BUILD/install/setup.bash" ] || { echo "error: run bash launch_scripts/setup_ros_env.sh first" >&2; exit 1; }
export STORK_BIN=${STORK_BIN:-$ROOT/target/debug/stork}
[ -x "$STORK_BIN" ] || { echo "error: $STORK_BIN is missing: cargo build first" >&2; exit 1; }
args=$(printf '%q ' "$@")
inner="ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && \
  set +u && source '$VENV/bin/activate' && source '$BUILD/install/setup.bash' && set -u && \
  export ROS_DISTRO=kilted && { python -m pytest -q -s -p no:cacheprovider tests/ros $args; rc=\$?; grep Udp: /proc/net/snmp; exit \$rc; }"
if [ "$(id -u)" = 0 ]; then
  unshare -n bash -c "$inner"
else
  unshare -rn bash -c "$inner"
fi
