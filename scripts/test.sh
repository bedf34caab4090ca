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
# The bare library (`--no-default-features`: no ROS, no async runtime, no command line) builds,
# lints and passes its unit tests on its own.
cargo build --locked --lib --no-default-features
if cargo clippy --version >/dev/null 2>&1; then
  cargo clippy --locked --lib --no-default-features -- -D warnings
fi
cargo test --locked --lib --no-default-features
# The offline command line (`--no-default-features --features cli`: predict, evaluate, bench,
# replay, dataset-to-bag) builds and lints without DDS or an HTTP server, and replays a bag.
if cargo tree --locked --no-default-features --features cli -e normal | grep -E "^.*(rustdds|ros2-client|axum) v"; then
  echo "error: the offline command line pulls in DDS or axum (above)" >&2
  exit 1
fi
if cargo clippy --version >/dev/null 2>&1; then
  cargo clippy --locked --no-default-features --features cli --bin stork -- -D warnings
fi
cargo build --locked --no-default-features --features cli --bin stork
target/debug/stork replay bags/icub_small.mcap --verbose false >/dev/null
# The Python venv (scikit-learn for the offline baselines, tested through `stork evaluate`).
bash scripts/setup_python.sh
export STORK_PYTHON="$PWD/.venv/bin/python"
# The ROS 2 Kilted venv with stork_msgs built by colcon (checked against the Rust mirrors).
bash launch_scripts/setup_ros_env.sh
# Debian's chromium and chromium-driver, and selenium in the ROS venv, for the dashboard's
# real-browser tests (tests/ros/test_dashboard.py).
bash scripts/setup_browser.sh
# Each benchmark once, as a smoke test.
cargo test --locked --benches
# The DDS Security build (`--features security`) links OpenSSL; the keystore script needs the
# openssl command.
if ! pkg-config --exists openssl 2>/dev/null || ! command -v openssl >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libssl-dev pkg-config openssl
  else
    echo "error: the security build needs libssl-dev, pkg-config and openssl (Debian packages)" >&2
    exit 1
  fi
fi
if cargo clippy --version >/dev/null 2>&1; then
  cargo clippy --locked --features security --bin stork -- -D warnings
fi
cargo build --locked --features security --bin stork
cp target/debug/stork target/debug/stork-security
# rclpy end-to-end tests of `stork node`, in a loopback-only network namespace (the security
# tests against the security build; the dashboard's in a real browser).
cargo build --locked --bin stork
# 50 kill -9 trials of tests/ros/test_crash.py (about 50 s); STORK_CRASH_TRIALS overrides.
STORK_SECURE_BIN=$PWD/target/debug/stork-security STORK_BROWSER_TESTS=1 \
  STORK_CRASH_TRIALS=${STORK_CRASH_TRIALS:-50} bash tests/ros/run.sh
# The repository as a colcon workspace package: built from a fresh copy, the install space
# checked, rclpy tests against the installed node (installs colcon-ros-cargo and
# cargo-ament-build if missing; about 4 minutes).
bash tests/colcon/run.sh
# Every unit, integration, golden and property test.
cargo test --locked --lib --bins --tests
