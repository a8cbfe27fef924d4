#!/usr/bin/env bash
# Issue 17 (2026-12-22, 2-core machine): the shipped config with a quarter of the training
# resets laid out packed side by side (configs/experiments/packed-mix-seedK.toml =
# configs/experiments/sim-seedK.toml + sim.packed_reset_fraction = 0.25), trained from
# scratch into runs/packed-mix-sK. Resumable (see ../train-seeds.sh).
# Usage: train.sh K [K …]
set -euo pipefail
exec bash docs/results/train-seeds.sh packed-mix packed-mix "$@"
