#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the models trained with the plan check and the palm
# guard (../trained-palm-guard-2026-12-21), evaluated as there (the reach config, 2 runs per
# scene) but with the fingers squeezing at 40 N instead of 20 N
# (configs/experiments/grip-40-seedK.toml = reach-seedK.toml with robot.gripper_force_n = 40).
# Two evaluations at a time; seed pairs 1 and 2 only (seed pair 3 was stopped: no effect).
# Usage: eval.sh K SUITE [SUITE …] (a suite of scenes/, or unseen-flat).
set -euo pipefail
k=$1; shift
exec bash docs/results/eval-seed.sh configs/experiments/grip-40-seed$k.toml \
  models/experiments/qpick-palm-guard-s$k-avg10 \
  docs/results/grip-40-2026-12-21/grip-40-s$k "$@"
