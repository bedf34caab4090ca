#!/usr/bin/env bash
# Whether single-precision predictions change any decision: `stork evaluate` on all 30 shuffles
# (normal, differenced, and with 3 classes never taught) and `stork replay` of the shipped bag in
# both orders, each run with expert.prediction_precision f64 and f32, compared decision by
# decision by scripts/compare_decisions.py. Usage: scripts/precision_proof.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-target/precision-proof}
mkdir -p "$out"
stork=${STORK:-target/release/stork}
data=${STORK_DATASET:-data/icub_grasp_dataset/iCubGraspDataset}
for p in f64 f32; do
  sed "s/^  prediction_precision: f[0-9]*$/  prediction_precision: $p/" config/stork.yaml >"$out/$p.yaml"
  grep -q "prediction_precision: $p" "$out/$p.yaml"
done
status=0
for mode in normal differenced unknown; do
  case $mode in
    normal) extra=() ;;
    differenced) extra=(--differenced) ;;
    unknown) extra=(--unknown-classes 3) ;;
  esac
  for p in f64 f32; do
    "$stork" evaluate --dataset "$data" --repeats 30 --prediction-precision "$p" "${extra[@]}" \
      --json "$out/evaluate-$mode-$p.json" --decisions "$out/decisions-$mode-$p.jsonl" \
      >"$out/evaluate-$mode-$p.txt" 2>/dev/null
  done
  echo -n "evaluate, $mode, 30 shuffles: "
  python3 scripts/compare_decisions.py "$out/decisions-$mode-f64.jsonl" "$out/decisions-$mode-f32.jsonl" || status=1
done
for order in as-recorded shuffled; do
  for p in f64 f32; do
    "$stork" replay bags/icub_grasps.mcap --order "$order" --verbose false --config "$out/$p.yaml" \
      --json "$out/replay-$order-$p.json" >/dev/null
  done
  echo -n "replay, $order: "
  python3 scripts/compare_decisions.py "$out/replay-$order-f64.json" "$out/replay-$order-f32.json" || status=1
done
exit $status
