#!/usr/bin/env bash
# One model (or the heuristic) evaluated with one config on suites, 2 runs per scene, each
# into OUT-SUITE (the experiments' eval.sh scripts of 2026-12-21 call it).
# Usage: eval-seed.sh CONFIG MODEL|heuristic OUT SUITE [SUITE …] (a suite of scenes/, or
# unseen-flat).
set -euo pipefail
q=${QPICK:-./target/release/qpick}
config=$1; model=$2; out=$3; shift 3
policy=(--model "$model")
[ "$model" = heuristic ] && policy=(--policy heuristic)
for suite in "$@"; do
  scenes=scenes/$suite
  [ "$suite" = unseen-flat ] && scenes=docs/results/unseen-2026-12-21/scenes-flat
  "$q" eval --config "$config" "${policy[@]}" --suite "$scenes" --runs 2 \
    --out "$out-$suite" > /dev/null 2>&1
done
