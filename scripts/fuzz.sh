#!/usr/bin/env bash
# Runs every cargo-fuzz target (fuzz/) for SECONDS each (default 180), on the stable toolchain:
# RUSTC_BOOTSTRAP=1 lets cargo-fuzz pass its -Z sanitizer flags to stable rustc. New units go
# to fuzz/work/<target> (not committed); the committed seeds in fuzz/corpus/<target> are read.
# A crash stops the script and leaves its reproducer in fuzz/artifacts/<target>/.
#   bash scripts/fuzz.sh [SECONDS] [TARGET...]
# FUZZ_LOCK=FILE runs each cargo command under `flock FILE` (machines shared by several builds).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-180}"
shift || true
export RUSTC_BOOTSTRAP=1
locked() {
  if [[ -n "${FUZZ_LOCK:-}" ]]; then flock "$FUZZ_LOCK" "$@"; else "$@"; fi
}
if ! cargo fuzz --version >/dev/null 2>&1; then
  locked cargo install cargo-fuzz --locked
fi
targets=("$@")
if [[ ${#targets[@]} -eq 0 ]]; then
  mapfile -t targets < <(cargo fuzz list)
fi
for t in "${targets[@]}"; do
  mkdir -p "fuzz/work/$t"
  echo "== $t: $seconds s" >&2
  locked cargo fuzz run "$t" "fuzz/work/$t" "fuzz/corpus/$t" -- \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1
done
