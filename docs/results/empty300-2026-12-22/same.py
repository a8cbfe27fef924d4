#!/usr/bin/env python3
"""Whether two evaluations of one model scored the same, run for run.

python3 docs/results/empty300-2026-12-22/same.py A/results.jsonl B/results.jsonl
Compares every run's outcome fields (objects in bin, workspace, elsewhere; attempts, grasps
held, places; transitions; robot time), not wall time, and prints the count that agree.
"""
import json
import sys

KEYS = ["scene_name", "run", "objects_in_bin", "objects_in_workspace", "objects_elsewhere",
        "attempts", "grasps_held", "places_ok", "transitions", "sim_time_s"]


def load(path):
    return [json.loads(line) for line in open(path) if line.strip()]


a, b = load(sys.argv[1]), load(sys.argv[2])
same = sum(all(x[k] == y[k] for k in KEYS) for x, y in zip(a, b))
print(f"{same} of {len(a)} runs identical ({len(b)} in the second file)")
for x, y in zip(a, b):
    diff = [(k, x[k], y[k]) for k in KEYS if x[k] != y[k]]
    if diff:
        print(x["scene_name"], x["run"], diff)
