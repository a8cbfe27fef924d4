#!/usr/bin/env bash
# Issue 17 (2026-12-21, 2-core machine): the push-and-grasp agent of ../push-reach-2026-12-21
# trained again from scratch with the place that clears a training scene bootstrapping on the
# refilled one (configs/experiments/push-clear-seedK.toml = reach-seedK.toml +
# controller.bootstrap_across_clearing = true): with push reward 0.5 and γ = 0.5 a push that
# only moves the last object is worth as much as grasping it, and the first agents pushed the
# last object until their runs ran out of tries. Seed pairs side by side. Resumable (see
# ../train-seeds.sh).
# Usage: train.sh K [K …]
set -euo pipefail
exec bash docs/results/train-seeds.sh --push push-clear push-clear "$@"
