#!/usr/bin/env bash
# Issues 12 and 15 (2026-12-21, night, 2-core machine): the shipped config as it is now
# (configs/sim.toml: the push-clear recipe, the 100-cell empty test) trained from scratch with
# the code that keeps the action after a reset, seed pairs 1 and 2 side by side
# (configs/experiments/sim-seedK.toml = configs/sim.toml with seed pair K's seeds), into
# runs/sim-sK. Resumable (see ../train-seeds.sh).
# Usage: train.sh K [K …]
set -euo pipefail
exec bash docs/results/train-seeds.sh sim sim "$@"
