#!/usr/bin/env python3
"""stop_rules.py's counterfactual STOPs for rules on the reach head's recent probabilities and
the goal memory's weight alone. usage: rules_reach.py FIT_PREFIX CHECK_PREFIX"""
import itertools, sys
import stop_rules as sr

def with_history(rows):
    for walk in rows.values():
        hist = []
        for r in walk:
            hist.append(r["reach"])
            r["min2"] = min(hist[-2:]) if len(hist) >= 2 else 0.0
            r["min3"] = min(hist[-3:]) if len(hist) >= 3 else 0.0
            r["mean3"] = sum(hist[-3:]) / 3 if len(hist) >= 3 else 0.0

rules = {}
for a in (0.5, 0.6, 0.7, 0.75, 0.8):
    rules[f"reach>={a}"] = (lambda a: lambda r: r["reach"] >= a)(a)
    rules[f"min2>={a}"] = (lambda a: lambda r: r["min2"] >= a)(a)
    rules[f"min3>={a}"] = (lambda a: lambda r: r["min3"] >= a)(a)
    rules[f"mean3>={a}"] = (lambda a: lambda r: r["mean3"] >= a)(a)
    for w in (1.0, 2.0, 3.0, 4.0):
        rules[f"reach>={a},w>={w}"] = (lambda a, w: lambda r: r["reach"] >= a and r["mw"] >= w)(a, w)
        rules[f"min2>={a},w>={w}"] = (lambda a, w: lambda r: r["min2"] >= a and r["mw"] >= w)(a, w)

fit, check = sr.load(sys.argv[1]), sr.load(sys.argv[2])
with_history(fit[1]); with_history(check[1])
print("shipped", sr.fmt(sr.outcome(*fit, lambda r: False)[0])[0], "| check", sr.fmt(sr.outcome(*check, lambda r: False)[0])[0])
scored = []
for name, rule in rules.items():
    out, added, inside = sr.outcome(*fit, rule)
    text, tot = sr.fmt(out)
    scored.append((tot[1], name, text, added, inside))
scored.sort(reverse=True)
for spl, name, text, added, inside in scored[:15]:
    out, a2, i2 = sr.outcome(*check, rules[name])
    print(f"{name:22s} {text} added {added} ({inside})\n{'  check':22s} {sr.fmt(out)[0]} added {a2} ({i2})")
