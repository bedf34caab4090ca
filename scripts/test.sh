#!/usr/bin/env bash
# Sets up and runs every test: formatting and lint checks (where the toolchain has them), the
# Python venvs (scikit-learn; ROS 2 with stork_msgs), the unit, integration, golden and property tests, and a smoke run of the benchmarks.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "error: cargo (the Rust toolchain) is required" >&2; exit 1; }
if cargo fmt --version >/dev/null 2>&1; then
  cargo fmt --check
else
  echo "note: rustfmt is not installed; format check skipped"
fi
if cargo clippy --version >/dev/null 2>&1; then
  cargo clippy --locked --all-targets -- -D warnings
else
  echo "note: clippy is not installed; lint check skipped"
fi
# The Python venv (scikit-learn for the offline baselines, tested through `stork evaluate`).
bash scripts/setup_python.sh
export STORK_PYTHON="$PWD/.venv/bin/python"
# The ROS 2 Kilted venv with stork_msgs built by colcon (checked against the Rust mirrors).
bash launch_scripts/setup_ros_env.sh
# Each benchmark once, as a smoke test.
cargo test --locked --benches
# rclpy end-to-end tests of `stork node`, in a loopback-only network namespace.
cargo build --locked --bin stork
# The issue's 50 kill -9 trials (about 50 s); STORK_CRASH_TRIALS overrides.
STORK_CRASH_TRIALS=${STORK_CRASH_TRIALS:-50} bash tests/ros/run.sh
# Every unit, integration, golden and property test.
cargo test --locked --lib --bins --tests
