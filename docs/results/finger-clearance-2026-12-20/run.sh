#!/usr/bin/env bash
# Issue 17: push-and-grasp trained from scratch with the open fingers kept off what the
# heightmap shows under them (controller.finger_clearance_m = 0.005), seed pairs 1 and 2,
# side by side on the 2-core VM (lockstep: learning does not depend on the wall clock), then
# evaluated on the flat and packed suites (2 runs per scene) with the same setting.
# Run from the repository root after `cargo build --release --workspace`.
set -euo pipefail
out=docs/results/finger-clearance-2026-12-20
q=./target/release/qpick
c1=configs/experiments/finger-clearance-seed1.toml
c2=configs/experiments/finger-clearance-seed2.toml
"$q" train --push --config $c1 --session runs/clear-s1 --iterations 3000 --quiet &
"$q" train --push --config $c2 --session runs/clear-s2 --iterations 3000 --quiet &
wait
"$q" ship --session runs/clear-s1 --name qpick-clear-s1 --out models/experiments
"$q" ship --session runs/clear-s2 --name qpick-clear-s2 --out models/experiments
run() { "$q" eval "$@" --runs 2 > /dev/null 2>&1; }
for suite in flat packed; do
  run --config $c1 --model models/experiments/qpick-clear-s1 --suite scenes/$suite --out $out/clear-s1-$suite &
  run --config $c2 --model models/experiments/qpick-clear-s2 --suite scenes/$suite --out $out/clear-s2-$suite &
  wait
done
