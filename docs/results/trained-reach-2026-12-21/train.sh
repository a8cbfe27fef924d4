#!/usr/bin/env bash
# Issue 12 (2026-12-21, 2-core machine): the recipe trained with the reach keys on as well
# (configs/experiments/reach-seedK.toml: palm-guard-seedK.toml plus
# controller.finger_clearance_m = 0.005 and controller.reachable_grasps_only = true), the
# config its models are evaluated with. Seed pairs 1 and 2 side by side, then 3 alone (its
# wall time is the clean figure). Resumable (see ../train-seeds.sh).
# Usage: train.sh K [K …]
set -euo pipefail
exec bash docs/results/train-seeds.sh reach reach "$@"
