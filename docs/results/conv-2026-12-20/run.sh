#!/usr/bin/env bash
# Issue 13 (2026-12-20, the 2-core VM, nothing else running): the light network beside PyTorch
# (three sittings of five interleaved rounds each), then the bench rows with densenet121 of the
# build before this session's convolution work (QPICK_BEFORE, optional) and of this one,
# alternating over three rounds, and the training-iteration rows of both. Summary:
# `python3 docs/results/conv-2026-12-20/summarize.py [DIR]`. OUT=DIR writes a later sitting's files elsewhere;
# TRAINING_ROUNDS=N (default 1) alternates the two builds' training rows N times.
set -euo pipefail
out=${OUT:-docs/results/conv-2026-12-20}
mkdir -p "$out"
q=${QPICK:-./target/release/qpick}
before=${QPICK_BEFORE:-}
for s in 1 2 3; do
  python3 inference/benches/torch_peer.py --qpick "$q" --rounds 5 --out $out/torch-peer-$s.md
done
for r in 1 2 3; do
  if [ -n "$before" ]; then "$before" bench --quick --full --only fcn --json > $out/bench-before-$r.json; fi
  "$q" bench --quick --full --only fcn --json > $out/bench-after-$r.json
done
rounds=${TRAINING_ROUNDS:-1}
for r in $(seq 1 "$rounds"); do
  suffix=""; [ "$rounds" -gt 1 ] && suffix="-$r"
  if [ -n "$before" ]; then "$before" bench --quick --only training --json > $out/bench-training-before$suffix.json; fi
  "$q" bench --quick --only training --json > $out/bench-training-after$suffix.json
done
