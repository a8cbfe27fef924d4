#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the models trained with the plan check and the palm
# guard (../trained-palm-guard-2026-12-21), evaluated as there (the reach config, 2 runs per
# scene) but with the bin's drop grid kept 8 cm inside its walls instead of 5 cm
# (configs/experiments/bin-margin-seedK.toml = reach-seedK.toml + controller.bin_drop_margin_m
# = 0.08). Two evaluations at a time.
# Usage: eval.sh K SUITE [SUITE …] (a suite of scenes/, or unseen-flat).
set -euo pipefail
out=docs/results/bin-margin-2026-12-21
q=${QPICK:-./target/release/qpick}
k=$1; shift
for suite in "$@"; do
  scenes=scenes/$suite
  [ "$suite" = unseen-flat ] && scenes=docs/results/unseen-2026-12-21/scenes-flat
  "$q" eval --config configs/experiments/bin-margin-seed$k.toml \
    --model models/experiments/qpick-palm-guard-s$k-avg10 \
    --suite $scenes --runs 2 --out $out/bin-margin-s$k-$suite > /dev/null 2>&1
done
