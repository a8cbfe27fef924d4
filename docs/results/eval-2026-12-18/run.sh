#!/usr/bin/env bash
# The three re-run seeds of the shipped recipe and the heuristic on both suites, 2 runs per
# scene, with the code of this commit (bin scoring, carry height). Two at a time on the 2-core
# VM (lockstep: the rates do not depend on it). Run from the repository root after
# `cargo build --release --workspace`.
set -euo pipefail
out=docs/results/eval-2026-12-18
q=./target/release/qpick
run() { "$q" eval "$@" --runs 2 > /dev/null 2>&1; }
for suite in flat tilted; do
  run --model models/experiments/qpick-shipped-s1-1730.safetensors --suite scenes/$suite --out $out/shipped-s1-$suite &
  run --model models/experiments/qpick-shipped-s2-1730.safetensors --suite scenes/$suite --out $out/shipped-s2-$suite &
  wait
  run --model models/experiments/qpick-shipped-s3-1730.safetensors --suite scenes/$suite --out $out/shipped-s3-$suite &
  run --policy heuristic --suite scenes/$suite --out $out/heuristic-$suite &
  wait
done
