#!/usr/bin/env bash
# Issue 12 (2026-12-22, 2-core machine): the shipped config with VPG's 300-cell empty test for
# the training resets (configs/experiments/empty300-seedK.toml), trained from scratch into
# runs/empty300-sK with today's code: beside docs/results/sim-recipe-2026-12-21 (100 cells,
# today's code) and the shipped recipe's own runs (300 cells, the code before the kept action).
# Resumable (see ../train-seeds.sh). Evaluate with configs/sim.toml (../eval-seed.sh).
# Usage: train.sh K [K …]
set -euo pipefail
exec bash docs/results/train-seeds.sh empty300 empty300 "$@"
