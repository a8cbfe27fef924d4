#!/usr/bin/env bash
# Issue 17: the heuristic and grasp-only seed pair 2 (trained without the check) on the flat
# suite with the fingers kept clear, the baselines beside clear-s{1,2}-flat. 2026-12-20 18:13 UTC.
set -euo pipefail
out=docs/results/finger-clearance-2026-12-20
q=./target/release/qpick
c=configs/experiments/finger-clearance-seed2.toml
"$q" eval --policy heuristic --config $c --suite scenes/flat --runs 2 --out $out/heuristic-flat-clear > /dev/null 2>&1 &
"$q" eval --config $c --model models/experiments/qpick-shipped-s2-1730.safetensors --suite scenes/flat --runs 2 --out $out/grasp-only-s2-flat-clear > /dev/null 2>&1 &
wait
