#!/bin/bash
# Issue 13 (2026-12-20 23:28 UTC): alternating rounds of `qpick bench --quick --only fcn` of several builds
# (the light rows; FULL=1 adds densenet121); rounds in OUT, medians printed. Run as
# `ab-light.sh 4 OUT BEFORE/qpick BANDS/qpick FINAL/qpick` (ab-light-rounds.txt: 96fdc14, 8ca33e7, 2b89e6f).
# usage: abn.sh rounds out bin...  (quick fcn rows incl. densenet if FULL=1, alternating)
rounds=$1; out=$2; shift 2; : > $out
for i in $(seq 1 $rounds); do for b in "$@"; do $b bench --quick ${FULL:+--full} --only fcn --json 2>/dev/null | python3 -c "
import json,sys;r={x['name']:x['median'] for x in json.load(sys.stdin)}
print('$b', r['fcn_light_network_forward_16_views'], r['fcn_light_training_step'], r['fcn_refine_padded_forward_16_rotations'], r['fcn_refine_padded_training_step'], r.get('fcn_densenet121_forward_16_rotations',0), r.get('fcn_densenet121_network_forward_16_views',0))" >> $out; done; done
python3 - $out <<'P'
import sys,statistics as st,collections
d=collections.defaultdict(list)
for l in open(sys.argv[1]):
    b,*v=l.split(); d[b].append([float(x) for x in v])
for b,rows in d.items():
    print(b, 'n=%d fwd16 %.1f  step %.2f  refine_fwd %.1f  refine_step %.1f dn_fwd %.0f dn_net %.0f' % ((len(rows),)+tuple(st.median(c) for c in zip(*rows))), ' min fwd16 %.1f step %.2f'%(min(r[0] for r in rows), min(r[1] for r in rows)))
P
