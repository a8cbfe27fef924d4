#!/usr/bin/env bash
# Issue 17 (2026-12-21, 2-core machine): the push-and-grasp agent trained from scratch with
# today's grasp recipe and arm (configs/experiments/reach-seedK.toml: the shipped recipe's
# palm-guard config plus the fingers kept 5 mm over what they would land on and the greedy
# choice passing over grasps that cannot hold) and `--push`. The fingers can no longer be
# driven into the 0.3 mm gaps of a packed row, so a push that opens one pays. Seed pairs run
# side by side. Resumable (see ../train-seeds.sh).
# Usage: train.sh K [K …]
set -euo pipefail
exec bash docs/results/train-seeds.sh --push reach push-reach "$@"
