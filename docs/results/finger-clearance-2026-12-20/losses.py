#!/usr/bin/env python3
"""How blocks were lost, per evaluation directory (sim truth, scoring only).

python3 docs/results/finger-clearance-2026-12-20/losses.py DIR ...
Reads the simulator's "a block left the workspace, not in the fingers" lines
(DIR/logs/sim-server.log) and sorts them by what the gripper was doing at that moment:
- flung: the fingers open (descending or about to close) and the block leaving at > 0.3 m/s;
- off the held block: the block above the tool point in a carry (it rode on the held one);
- out of the bin: the block leaving near the bin (dropped there, then bounced or rolled out);
- over the edge: slow (≤ 0.3 m/s) and low at the workspace's edge (pushed or nudged);
- other.
A block that comes back inside (or into the bin) and leaves again is counted again.
"""
import re
import sys

BIN_CENTRE = (0.0, -0.5)
LINE = re.compile(
    r"at_m=\[([-\d.e]+), ([-\d.e]+), ([-\d.e]+)\] speed_m_s=([-\d.e]+) "
    r"tool_m=\[([-\d.e]+), ([-\d.e]+), ([-\d.e]+)\] gripper_width_m=([-\d.e]+)"
)
ANSI = re.compile(r"\x1b\[[0-9;]*m")


def kind(x, y, z, speed, tx, ty, tz, width):
    if abs(x - BIN_CENTRE[0]) < 0.3 and abs(y - BIN_CENTRE[1]) < 0.3:
        return "out of the bin"
    if z > tz and tz > 0.12:
        return "off the held block"
    if width >= 0.08 and speed > 0.3:
        return "flung"
    if speed <= 0.3 and z < 0.08:
        return "over the edge"
    return "other"


for d in sys.argv[1:]:
    counts = {}
    for line in open(f"{d}/logs/sim-server.log", errors="replace"):
        if "a block left the workspace" not in line:
            continue
        m = LINE.search(ANSI.sub("", line))
        if not m:
            continue
        k = kind(*map(float, m.groups()))
        counts[k] = counts.get(k, 0) + 1
    total = sum(counts.values())
    parts = ", ".join(f"{k} {n}" for k, n in sorted(counts.items(), key=lambda kv: -kv[1]))
    print(f"{d}: {total} blocks left the workspace not in the fingers ({parts or 'none'})")
