#!/usr/bin/env python3
"""How long two training logs choose the same actions with the same Q-values.

python3 docs/results/determinism-2026-12-22/same_actions.py A/transitions.jsonl B/transitions.jsonl
Compares each transition's iteration, primitive, rotation, cell, reward, predicted Q and next
max Q in order, and prints the length of the identical prefix (and the first difference).
"""
import json
import sys

FIELDS = ["iteration", "primitive", "rotation_index", "row", "col", "reward", "predicted_q",
          "next_max_q"]


def load(path):
    return [json.loads(line) for line in open(path) if line.strip()]


def key(t):
    return tuple(t.get(f, 0) for f in FIELDS)


a, b = load(sys.argv[1]), load(sys.argv[2])
n = 0
while n < min(len(a), len(b)) and key(a[n]) == key(b[n]):
    n += 1
print(f"{n} identical transitions ({len(a)} and {len(b)} in the logs)")
if n < min(len(a), len(b)):
    print("first difference:", dict(zip(FIELDS, key(a[n]))), dict(zip(FIELDS, key(b[n]))))
