#!/usr/bin/env bash
# Issue 12 (2026-12-22, 2-core machine): the shipped recipe trained again with the code that
# trained it (commit 86ea9dc: the action after a reset dropped) on three new seed pairs
# (configs/experiments/push-clear-seed{4,5,6}.toml), into runs/push-clear-sK. Beside the six
# runs of today's code (docs/results/sim-recipe-2026-12-21, docs/results/empty300-2026-12-22):
# if the shipped recipe's 1,000-iteration curve was a draw of the seeds, new seeds with its own
# code land where today's do. Build that code first and point QPICK at it:
#   git worktree add --detach /tmp/old86 86ea9dc
#   (cd /tmp/old86 && CARGO_TARGET_DIR=/tmp/old86-target cargo build --release --workspace)
#   QPICK=/tmp/old86-target/release/qpick bash docs/results/shipped-code-2026-12-22/train.sh 4 5 6
# Resumable (see ../train-seeds.sh). Evaluate with configs/sim.toml (eval.sh).
# Usage: train.sh K [K …]
set -euo pipefail
exec bash docs/results/train-seeds.sh --push push-clear push-clear "$@"
