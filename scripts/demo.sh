#!/usr/bin/env bash
# The main job on a fresh machine (no ROS needed): build stork, replay the shipped bag of 200
# real iCub grasps through the node's pipeline (a decision per grasp, then the true label is
# taught), then STORK-GP on shipped regression series and the online evaluation protocol.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "error: cargo (the Rust toolchain) is required" >&2; exit 1; }
cargo build --release --locked --bin stork
out="${STORK_DEMO_OUT:-target/demo}"
mkdir -p "$out"
echo "== stork replay: 200 real grasps of 10 objects, shuffled, learning from each label"
./target/release/stork replay bags/icub_grasps.mcap --config config/stork.yaml \
  --order shuffled --seed 1 --plot-dir "$out/plots"
echo
echo "== STORK-GP on the Lorenz series (x(t) -> x(t+1), tau = 5, 200 basis vectors, 4000 steps)"
./target/release/stork predict \
  --input data/reference/otl/input_lorenz.csv --steps 4000 \
  --tau 5 --capacity 200 --length-scale 0.0735 --rho 1.4142135623730951 \
  --signal-variance 0.00582 --noise-variance 5.82e-6 --novelty-eps 1e-4 \
  --out "$out/lorenz_predictions.csv"
echo
echo "== STORK-GP on the Henon map (the reference run of data/reference/otl, 600 steps)"
./target/release/stork predict \
  --input data/reference/otl/input_henon.csv --steps 600 \
  --tau 5 --capacity 40 --length-scale 0.359 --rho 2.23606797749979 \
  --signal-variance 0.582 --noise-variance 0.000582 \
  --out "$out/henon_predictions.csv"
echo
echo "== STORK-TC on the iCub grasp dataset (10 classes x 20 grasps, online protocol, 5 shuffles)"
./target/release/stork evaluate \
  --dataset data/icub_grasp_dataset/iCubGraspDataset --config config/stork.yaml \
  --repeats 5 --json "$out/evaluate.json" --plot-dir "$out/plots"
