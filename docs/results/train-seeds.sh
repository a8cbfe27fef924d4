#!/usr/bin/env bash
# Seed pairs of one recipe trained side by side from scratch, 3,000 iterations each, into
# runs/SESSION-sK (log runs/SESSION-sK.log), from configs/experiments/STEM-seedK.toml; with
# --push, the push-and-grasp agent. The experiments' train.sh scripts of 2026-12-21 call it.
# Resumable: run `qpick train --resume --session runs/SESSION-sK` for an interrupted one.
# Usage: train-seeds.sh [--push] STEM SESSION K [K …]
set -euo pipefail
q=${QPICK:-./target/release/qpick}
agent=()
if [ "${1:-}" = --push ]; then agent=(--push); shift; fi
stem=$1; session=$2; shift 2
mkdir -p runs
for k in "$@"; do
  "$q" train "${agent[@]}" --config configs/experiments/$stem-seed$k.toml \
    --session runs/$session-s$k --iterations 3000 --quiet > runs/$session-s$k.log 2>&1 &
done
wait
