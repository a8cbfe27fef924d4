#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the recipe trained with the reach keys on as well
# (configs/experiments/reach-seedK.toml: palm-guard-seedK.toml plus
# controller.finger_clearance_m = 0.005 and controller.reachable_grasps_only = true), the
# config its models are evaluated with. Seed pairs 1 and 2 side by side, then 3 alone (its
# wall time is the clean figure). Resumable: add --resume to a command.
# Usage: train.sh K [K …]
set -euo pipefail
q=${QPICK:-./target/release/qpick}
mkdir -p runs
for k in "$@"; do
  "$q" train --config configs/experiments/reach-seed$k.toml --session runs/reach-s$k \
    --iterations 3000 > runs/reach-s$k.log 2>&1 &
done
wait
