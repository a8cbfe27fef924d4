#!/usr/bin/env python3
"""Evaluation runs that ended with objects still in the workspace, by how many were left.

python3 docs/results/push-reach-2026-12-21/left.py DIR [DIR ...]
For each directory (results.jsonl of one `qpick eval`): the runs, and how many of them ended
with 1, 2, … objects in the workspace (the run stopped on its consecutive-failure rule or its
action limit; sim truth, scoring only).
"""
import json
import sys
from collections import Counter

for d in sys.argv[1:]:
    runs = [json.loads(l) for l in open(f"{d}/results.jsonl") if l.strip()]
    left = Counter(r["objects_in_workspace"] for r in runs if r["objects_in_workspace"] > 0)
    parts = ", ".join(f"{n} left: {c}" for n, c in sorted(left.items())) or "none"
    print(f"{d}: {len(runs)} runs; ended with objects in the workspace: {parts}")
