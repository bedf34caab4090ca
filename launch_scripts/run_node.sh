#!/usr/bin/env bash
# Starts the stork node with config/stork.yaml (building the release binary if needed).
# Extra arguments go to the node, e.g.:
#   bash launch_scripts/run_node.sh --model-dir /tmp/models --ros-args -p decision.confidence_threshold:=0.95
# On the shared development machines DDS must stay on loopback: run it inside
#   unshare -n bash -c 'ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; ...'
# together with every process that talks to it. On a robot, run it as is.
# DDS Security: STORK_FEATURES=security builds with it; then add
#   --security-enclave keystore/enclaves/stork (scripts/make_keystore.sh, docs/dds-security.md).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${STORK_BIN:-target/release/stork}
if [ ! -x "$BIN" ]; then
  cargo build --release --locked --bin stork ${STORK_FEATURES:+--features "$STORK_FEATURES"}
fi
export ROS_DISTRO=${ROS_DISTRO:-kilted}
exec "$BIN" node --config "${STORK_CONFIG:-config/stork.yaml}" "$@"
