#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the recipe (mirror augmentation, 3,000 iterations)
# trained with controller.plan_before_commit and controller.guard_watches_palm on
# (configs/experiments/palm-guard-seedK.toml: mirror-seedK.toml plus the two keys), seed
# pairs 1 and 2 side by side, then 3. Resumable: add --resume to a command.
# Usage: train.sh K [K …]
set -euo pipefail
q=${QPICK:-./target/release/qpick}
for k in "$@"; do
  "$q" train --config configs/experiments/palm-guard-seed$k.toml --session runs/palm-guard-s$k \
    --iterations 3000 > runs/palm-guard-s$k.log 2>&1 &
done
wait
