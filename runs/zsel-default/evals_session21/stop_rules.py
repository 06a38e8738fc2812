#!/usr/bin/env python3
"""Counterfactual STOP rules on the shipped decoding's real walks (examples/stop_signals.rs).

A rule that only adds STOPs leaves every walk as it was until it first fires, so its outcome
follows from the recorded rows: the episode ends at the first row where the rule fires (success
if that row is `inside`, SPL = start distance / max(path so far, start distance)), or as it did.

usage: stop_rules.py FIT_PREFIX [CHECK_PREFIX ...]   (prefix of *_steps.csv / *_episodes.csv)
"""
import csv, itertools, math, sys
from collections import defaultdict


def load(prefix):
    eps = {}
    with open(prefix + "_episodes.csv") as f:
        for r in csv.DictReader(f):
            eps[(r["difficulty"], int(r["episode"]))] = dict(
                success=int(r["success"]), spl=float(r["spl"]), d0=float(r["start_distance"]))
    rows = defaultdict(list)
    with open(prefix + "_steps.csv") as f:
        for r in csv.DictReader(f):
            rows[(r["difficulty"], int(r["episode"]))].append(dict(
                step=int(r["step"]), inside=int(r["inside"]), path=float(r["path"]),
                reach=float(r["reach"]), pstop=float(r["policy_stop"]),
                mw=float(r["memory_weight"]), ma=int(r["memory_age"]),
                md=float(r["memory_distance"]), off=float(r["heading_off_deg"]),
                action=int(r["action"])))
    # Recent reach maxima, the features a rule may read at each row.
    for walk in rows.values():
        hist = []
        for r in walk:
            hist.append(r["reach"])
            for k in (3, 6, 12, 24):
                r[f"rmax{k}"] = max(hist[-k:])
    return eps, rows


def outcome(eps, rows, rule):
    """(success %, SPL %, STOPs the rule added, of them inside) per difficulty and summed."""
    per = defaultdict(lambda: [0.0, 0.0, 0])
    added = inside = 0
    for key, e in eps.items():
        walk = rows[key]
        s, spl = e["success"], e["spl"]
        for r in walk:
            if r["action"] == 0:
                break  # the decoding's own STOP comes first
            if rule(r):
                added += 1
                inside += r["inside"]
                s = r["inside"]
                spl = s * e["d0"] / max(r["path"], e["d0"], 1e-3)
                break
        p = per[key[0]]
        p[0] += s; p[1] += spl; p[2] += 1
    out = {d: (100 * a / n, 100 * b / n) for d, (a, b, n) in per.items()}
    return out, added, inside


def fmt(out):
    cells = " ".join(f"{d} {s:.1f}/{p:.1f}" for d, (s, p) in sorted(out.items()))
    tot = (sum(s for s, _ in out.values()), sum(p for _, p in out.values()))
    return f"{cells} | sum {tot[0]:.1f}/{tot[1]:.1f}", tot


RULES = {}
for a in (0.2, 0.3, 0.4, 0.5, 0.6, 0.7):
    RULES[f"policy_stop>={a}"] = (lambda a: lambda r: r["pstop"] >= a)(a)
for d, w in itertools.product((0.25, 0.5, 0.75, 1.0), (0.3, 0.6, 1.0, 1.5, 2.0, 3.0)):
    RULES[f"memory<={d}m,w>={w}"] = (lambda d, w: lambda r: r["md"] <= d and r["mw"] >= w)(d, w)
for k, b, d in itertools.product((3, 6, 12, 24), (0.4, 0.5, 0.6, 0.7, 0.8), (0.5, 0.75, 1.0)):
    RULES[f"rmax{k}>={b},memory<={d}m"] = (
        lambda k, b, d: lambda r: r[f"rmax{k}"] >= b and r["md"] <= d)(k, b, d)
for k, b, a in itertools.product((6, 12, 24), (0.4, 0.6, 0.8), (0.1, 0.2, 0.3)):
    RULES[f"rmax{k}>={b},policy_stop>={a}"] = (
        lambda k, b, a: lambda r: r[f"rmax{k}"] >= b and r["pstop"] >= a)(k, b, a)

if __name__ == "__main__":
    fit = load(sys.argv[1])
    checks = [load(p) for p in sys.argv[2:]]
    base = outcome(*fit, lambda r: False)
    print("shipped", fmt(base[0])[0])
    scored = []
    for name, rule in RULES.items():
        out, added, inside = outcome(*fit, rule)
        text, tot = fmt(out)
        scored.append((tot[1], tot[0], name, text, added, inside))
    scored.sort(reverse=True)
    for spl, s, name, text, added, inside in scored[:25]:
        print(f"{name:32s} {text}  added {added} ({inside} inside)")
        for c in checks:
            out, a2, i2 = outcome(*c, RULES[name])
            print(f"{'  check':32s} {fmt(out)[0]}  added {a2} ({i2} inside)")
