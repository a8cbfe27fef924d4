#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the recipe (mirror augmentation, 3,000 iterations)
# trained with controller.plan_before_commit and controller.guard_watches_palm on
# (configs/experiments/palm-guard-seedK.toml: mirror-seedK.toml plus the two keys), seed
# pairs 1 and 2 side by side, then 3. Resumable (see ../train-seeds.sh).
# Usage: train.sh K [K …]
set -euo pipefail
exec bash docs/results/train-seeds.sh palm-guard palm-guard "$@"
