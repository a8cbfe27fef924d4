#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the models trained with the plan check and the palm
# guard (../trained-palm-guard-2026-12-21), evaluated as there (the reach config, 2 runs per
# scene) but with the bin's drop grid kept 8 cm inside its walls instead of 5 cm
# (configs/experiments/bin-margin-seedK.toml = reach-seedK.toml + controller.bin_drop_margin_m
# = 0.08). Two evaluations at a time.
# Usage: eval.sh K SUITE [SUITE …] (a suite of scenes/, or unseen-flat).
set -euo pipefail
k=$1; shift
exec bash docs/results/eval-seed.sh configs/experiments/bin-margin-seed$k.toml \
  models/experiments/qpick-palm-guard-s$k-avg10 \
  docs/results/bin-margin-2026-12-21/bin-margin-s$k "$@"
