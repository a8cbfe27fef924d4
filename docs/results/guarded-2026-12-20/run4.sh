#!/usr/bin/env bash
# Issues 15 and 17 (2026-12-20, 2-core machine, beside two trainings): with the force-limited
# arm (configs/experiments/guarded.toml), the heuristic adapted to it (final code: the open
# fingers' footprints checked, the next clear rotation after a failure, the plain choice
# before a repeat) on the flat and packed suites; then push-loss-s1 and the shipped
# grasp-only model (both trained with the unbounded arm) on the packed suite.
set -euo pipefail
out=docs/results/guarded-2026-12-20
q=${QPICK:-./target/release/qpick}
c=configs/experiments/guarded.toml
run() { "$q" eval "$@" --config $c --runs 2 > /dev/null 2>&1; }
run --policy heuristic --suite scenes/flat --out $out/heuristic-adapted-flat
run --policy heuristic --suite scenes/packed --out $out/heuristic-adapted-packed
run --model models/experiments/qpick-push-loss-s1.safetensors --suite scenes/packed --out $out/push-loss-s1-packed
run --model models/qpick.safetensors --suite scenes/packed --out $out/shipped-packed
