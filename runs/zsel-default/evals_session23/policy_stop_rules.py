#!/usr/bin/env python3
"""The policy's own STOP beside the reach head, as a counterfactual on stop_signals walks.

`decoding.policy_stop_from_by_modality: {image: t}` STOPs wherever the policy's STOP
probability reaches t, on top of the head's rule. Adding STOPs only ends walks early, so
its success and SPL follow from the recorded rows (session 21's stop_rules.py, reused).

usage: policy_stop_rules.py PREFIX [PREFIX ...]   (prefix of *_steps.csv / *_episodes.csv)
"""
import os, sys
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "evals_session21"))
from stop_rules import load, outcome, fmt  # noqa: E402

THRESHOLDS = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)

for prefix in sys.argv[1:]:
    eps, rows = load(prefix)
    print(prefix)
    print(f"  {'head alone':18s} {fmt(outcome(eps, rows, lambda r: False)[0])[0]}")
    for t in THRESHOLDS:
        out, added, inside = outcome(eps, rows, lambda r, t=t: r["pstop"] >= t)
        print(f"  policy_stop>={t:<6} {fmt(out)[0]}  added {added} ({inside} inside)")
