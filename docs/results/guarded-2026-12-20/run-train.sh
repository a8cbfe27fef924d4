#!/usr/bin/env bash
# Issues 15 and 17 (2026-12-20, 2-core machine): push-and-grasp and grasp-only agents trained
# from scratch with the force-limited arm (configs/experiments/guarded.toml: protective stop
# on object contact forces over 150 N, guarded descents and pushes that stop at 30 N and
# carry on), seed pair 1 each, side by side (lockstep: learning does not depend on the wall
# clock); then shipped to models/experiments. Resumable: `qpick train --resume`.
set -euo pipefail
q=${QPICK:-./target/release/qpick}
c=configs/experiments/guarded.toml
"$q" train --push --config $c --session runs/guarded-push-s1 --iterations 3000 --quiet &
"$q" train --config $c --session runs/guarded-grasp-s1 --iterations 3000 --quiet &
wait
"$q" ship --session runs/guarded-push-s1 --name qpick-guarded-push-s1 --out models/experiments
"$q" ship --session runs/guarded-grasp-s1 --name qpick-guarded-grasp-s1 --out models/experiments
