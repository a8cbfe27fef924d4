#!/usr/bin/env bash
# Deterministic training (2026-12-22): the shipped config's seed pair 1 trained twice side by
# side, 200 iterations each, into runs/det-a and runs/det-b, and the two logs compared action by
# action (same_actions.py). Compare either with runs/sim-s1 (the same config trained before the
# fix) to see where the old schedule parted.
set -euo pipefail
q=${QPICK:-./target/release/qpick}
for r in a b; do
  "$q" train --config configs/experiments/sim-seed1.toml --session runs/det-$r --iterations 200 \
    --quiet > runs/det-$r.log 2>&1 &
done
wait
python3 docs/results/determinism-2026-12-22/same_actions.py runs/det-a/transitions.jsonl runs/det-b/transitions.jsonl
