#!/usr/bin/env bash
# Builds the Zenoh probe (its own target directory; about 6 minutes the first time on 2 cores)
# and runs it inside a loopback-only network namespace: fleet records from one site to another
# through a Zenoh router (docs/fleet.md, "Between sites").
set -euo pipefail
cd "$(dirname "$0")"
cargo build --release
ROOT=$(cd ../.. && pwd)
bash "$ROOT/launch_scripts/in_loopback_ns.sh" "$PWD/target/release/zenoh-probe"
