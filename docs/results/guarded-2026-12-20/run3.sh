#!/usr/bin/env bash
# Issues 15 and 17 (2026-12-20, 2-core machine): the heuristic adapted to the force-limited
# arm (it checks the open fingers' footprints against the heightmap, and tries the next clear
# rotation where one failed on the unchanged scene), on the flat and packed suites.
set -euo pipefail
out=docs/results/guarded-2026-12-20
q=${QPICK:-./target/release/qpick}
c=configs/experiments/guarded.toml
for suite in flat packed; do
  "$q" eval --policy heuristic --config $c --suite scenes/$suite --runs 2 --out $out/heuristic-adapted-$suite > /dev/null 2>&1
done
