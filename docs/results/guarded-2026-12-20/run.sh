#!/usr/bin/env bash
# Issues 15 and 17: the heuristic and the shipped grasp-only model on the flat suite with a
# force-limited arm (configs/experiments/guarded.toml: protective stop on object contact
# forces over 150 N, guarded descents and pushes that stop at 30 N and carry on), beside
# their figures without it (docs/results/eval-2026-12-15b/heuristic-flat and the README's
# shipped-model table) and with the stop but no guard
# (docs/results/eval-2026-12-15c/heuristic-flat-object-force-stop). 2026-12-20, 2-core machine,
# at 6dc3fe9: the heuristic was not adapted to the guard yet (since 365876d it adapts whenever
# the guard is on, so this heuristic row cannot be re-run at later commits).
set -euo pipefail
out=docs/results/guarded-2026-12-20
q=${QPICK:-./target/release/qpick}
c=configs/experiments/guarded.toml
"$q" eval --policy heuristic --config $c --suite scenes/flat --runs 2 --out $out/heuristic-flat > /dev/null 2>&1 &
"$q" eval --config $c --model models/qpick.safetensors --suite scenes/flat --runs 2 --out $out/shipped-flat > /dev/null 2>&1 &
wait
