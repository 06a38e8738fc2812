#!/usr/bin/env python3
"""Where the SPL goes on recorded walks (examples/stop_signals.rs output STEM_steps.csv and
STEM_episodes.csv): per difficulty, the SPL a perfect STOP at the first arrival would add,
split by what each episode did instead; then the first stretch inside the success region.

usage: arrival_decomposition.py STEM [STEM ...]   (numpy)"""
import sys
from collections import defaultdict
import numpy as np


def load(stem):
    r = np.genfromtxt(stem + '_steps.csv', delimiter=',', names=True, dtype=None, encoding=None)
    e = np.genfromtxt(stem + '_episodes.csv', delimiter=',', names=True, dtype=None, encoding=None)
    eps = defaultdict(list)
    for i, row in enumerate(r):
        eps[(row['difficulty'], row['episode'])].append(i)
    info = {(x['difficulty'], x['episode']): x for x in e}
    return r, eps, info


def decomposition(r, eps, info):
    for d in ['easy', 'medium', 'hard']:
        loss = defaultdict(float)
        n = 0
        for k, idx in eps.items():
            if k[0] != d:
                continue
            n += 1
            x, rr = info[k], r[idx]
            ins = np.nonzero(rr['inside'])[0]
            if len(ins) == 0:
                continue
            f = ins[0]
            p, l = rr['path'][f], x['start_distance']
            after = rr['path'][-1] - p
            if not x['success']:
                kind = 'fail_limit' if x['steps'] >= 1000 else 'fail_stop'
            else:
                kind = 'succ_after<1' if after < 1 else ('succ_after1-4' if after < 4 else 'succ_after>4')
            loss[kind] += l / max(p, l) - x['spl']
        print(d, ' '.join('%s %.1f' % (k, 100 * v / n) for k, v in sorted(loss.items())))


def first_stretch(r, eps, info):
    res = defaultdict(list)
    for k, idx in eps.items():
        rr = r[idx]
        ins = np.nonzero(rr['inside'])[0]
        if len(ins) == 0:
            continue
        f = j = ins[0]
        while j < len(rr) and rr['inside'][j]:
            j += 1
        s = rr[f:j]
        faced = s['heading_off_deg'] <= 30
        res[k[0]].append((len(s), faced.any(), s['reach'][faced].max() if faced.any() else -1,
                          (rr['action'][f:j] == 0).any(), s['distance'].min()))
    for d, v in res.items():
        v = np.array(v, dtype=float)
        print(d, 'arrivals', len(v), 'stretch len med', np.median(v[:, 0]),
              'faced<=30 share %.2f' % v[:, 1].mean(),
              'stopped in first stretch %.2f' % v[:, 3].mean(),
              'faced & max p>=0.85 %.2f' % (v[:, 2] >= 0.85).mean(),
              'faced & max p 0.5-0.85 %.2f' % ((v[:, 2] >= 0.5) & (v[:, 2] < 0.85)).mean(),
              'min dist in stretch med %.2f' % np.median(v[:, 4]))


if __name__ == '__main__':
    for stem in sys.argv[1:]:
        print('==', stem)
        data = load(stem)
        decomposition(*data)
        first_stretch(*data)
