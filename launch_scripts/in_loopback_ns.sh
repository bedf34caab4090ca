#!/usr/bin/env bash
# Runs a command inside a new loopback-only network namespace with the ROS venv and stork_msgs
# sourced: DDS never leaves loopback. Used by tests/ros/run.sh and `stork bench speed --e2e`.
#   bash launch_scripts/in_loopback_ns.sh python launch_scripts/e2e_latency.py --json out.json
# Needs launch_scripts/setup_ros_env.sh to have run ($STORK_ROS_VENV, $STORK_ROS_BUILD override).
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
VENV=${STORK_ROS_VENV:-$ROOT/.venv-ros}
BUILD=${STORK_ROS_BUILD:-$ROOT/target/ros}
[ -f "$BUILD/install/setup.bash" ] || { echo "error: run bash launch_scripts/setup_ros_env.sh first" >&2; exit 1; }
args=$(printf '%q ' "$@")
inner="ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && \
  set +u && source '$VENV/bin/activate' && source '$BUILD/install/setup.bash' && set -u && \
  export ROS_DISTRO=kilted && { $args; rc=\$?; echo \"UDP counters in the namespace: \$(grep Udp: /proc/net/snmp | tail -1)\" >&2; exit \$rc; }"
if [ "$(id -u)" = 0 ]; then
  exec unshare -n bash -c "$inner"
else
  exec unshare -rn bash -c "$inner"
fi
