#!/usr/bin/env bash
# Issue 12 (2026-12-20 23:55–00:01 UTC, 2-core machine, alone, with the build of 96fdc14 that
# trained them; the convolution code after it is tested against candle's own ops to 1e-4): the grasp-only agents of
# seed pairs 2 and 3 trained with the force-limited arm on the random-orientation and packed
# suites (2 runs per scene, each with its own seed config as on the flat suite), two
# evaluations at a time; with seed pair 1's runs these give three seeds on every suite.
set -euo pipefail
out=docs/results/guarded-2026-12-20
q=${QPICK:-./target/release/qpick}
run() {
  local s=$1 suite=$2
  "$q" eval --config configs/experiments/guarded-seed$s.toml --model models/experiments/qpick-guarded-grasp-s$s \
    --suite scenes/$suite --runs 2 --out $out/guarded-grasp-s$s-$suite > /dev/null 2>&1
}
run 2 tilted & run 3 tilted & wait
run 2 packed & run 3 packed & wait
