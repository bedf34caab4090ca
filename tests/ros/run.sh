#!/usr/bin/env bash
# Runs the rclpy end-to-end tests of tests/ros inside a loopback-only network namespace (DDS
# never leaves loopback), against the stork binary ($STORK_BIN, default target/debug/stork).
# Needs the ROS venv of launch_scripts/setup_ros_env.sh.
set -euo pipefail
cd "$(dirname "$0")/../.."
export STORK_BIN=${STORK_BIN:-$PWD/target/debug/stork}
[ -x "$STORK_BIN" ] || { echo "error: $STORK_BIN is missing: cargo build first" >&2; exit 1; }
exec bash launch_scripts/in_loopback_ns.sh python -m pytest -q -s -p no:cacheprovider tests/ros "$@"
