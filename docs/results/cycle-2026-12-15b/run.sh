#!/bin/bash
# Cycle-time measurements of the fast cycle with the blended approach (2026-12-15, later; README "Cycle time").
# Run from the repository root with a release build, on a quiet machine:
#   docs/results/cycle-2026-12-15b/run.sh
# 1. The shipped model on scenes/flat, 2 runs per scene (qpick cycle-time --eval / --transitions, qpick report --eval).
# 2. qpick bench --only training, fast and classic cycle alternating, 2 rounds each (the classic one with
#    cycle = "classic" in the same config).
# The 3,000-iteration training run (train-3000-fast-s1.*) was `qpick train --session runs/fast-s1 --iterations 3000`.
set -eu
C=docs/results/cycle-2026-12-15b
./target/release/qpick eval --model models/experiments/qpick-refine-bounded-seed3.safetensors --suite scenes/flat --runs 2 --out $C/eval-flat-fast-blended > /dev/null
cp configs/sim.toml /tmp/sim.toml.orig
trap 'cp /tmp/sim.toml.orig configs/sim.toml' EXIT
for r in 1 2; do
  ./target/release/qpick bench --only training --json > $C/train-fast-$r.json
  sed 's/^cycle = "fast"/cycle = "classic"/' /tmp/sim.toml.orig > configs/sim.toml
  ./target/release/qpick bench --only training --json > $C/train-classic-$r.json
  cp /tmp/sim.toml.orig configs/sim.toml
done
