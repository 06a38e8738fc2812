#!/usr/bin/env python3
"""The reach head's probability on the shipped decoding's real walks by true geodesic distance to
the goal and heading off the goal view (examples/stop_signals.rs), and how far the goal memory's
guess lies from the truth. usage: reach_by_distance.py PREFIX"""
import csv, sys
from statistics import median

rows = list(csv.DictReader(open(sys.argv[1] + "_steps.csv")))
def q(xs, f):
    xs = sorted(xs); return xs[min(len(xs) - 1, int(f * len(xs)))]
print("true distance (m), heading off (°): steps, reach median / q90, share >= 0.5 / >= 0.85")
for lo, hi in [(0, .5), (.5, .9), (.9, 1.2), (1.2, 2), (2, 3), (3, 5), (5, 1e9)]:
    for hlo, hhi in [(0, 30), (30, 90), (90, 181)]:
        r = [float(x["reach"]) for x in rows if lo <= float(x["distance"]) < hi
             and hlo <= float(x["heading_off_deg"]) < hhi]
        if r:
            print(f"{lo}-{hi if hi < 1e9 else 'inf'} m, {hlo}-{hhi}°: {len(r):6d}, {median(r):.3f} / {q(r, .9):.3f}, "
                  f"{sum(v >= .5 for v in r) / len(r):.3f} / {sum(v >= .85 for v in r) / len(r):.3f}")
print("goal memory seen within 10 steps: its distance (m) -> true distance median [q25, q75], share inside")
live = [x for x in rows if 0 <= int(x["memory_age"]) <= 10 and float(x["distance"]) < 1e9]
for lo, hi in [(0, .5), (.5, 1), (1, 1.5), (1.5, 2.5)]:
    r = [x for x in live if lo <= float(x["memory_distance"]) < hi]
    if r:
        d = [float(x["distance"]) for x in r]
        print(f"{lo}-{hi} m: {len(r)} steps, {median(d):.2f} [{q(d, .25):.2f}, {q(d, .75):.2f}], "
              f"{sum(int(x['inside']) for x in r) / len(r):.2f}")
