#!/usr/bin/env python3
"""An arrival detector fitted on the shipped decoding's real walks (examples/stop_signals.rs):
logistic regression or a one-layer MLP from the policy's value and GRU state and the decoding's
scalar signals to `inside` (a STOP here succeeds), fitted on FIT (training houses), its
threshold judged by the counterfactual STOP rule on CHECK walks (validation; stop_rules.py).

usage: arrival_probe.py linear|mlp FIT_PREFIX[,FIT_PREFIX...] CHECK_PREFIX [CHECK_PREFIX ...]
"""
import sys
import numpy as np
import stop_rules

SCALARS = ["reach", "rmax3", "rmax6", "rmax12", "pstop", "mw", "ma", "md"]


def features(prefix):
    eps, rows = stop_rules.load(prefix)
    raw = np.fromfile(prefix + "_hidden.f32", dtype="<f4")
    # Rows in file order: the steps CSV's order, which load() keeps per episode.
    order = []
    with open(prefix + "_steps.csv") as f:
        next(f)
        for line in f:
            d, e = line.split(",", 2)[:2]
            order.append((d, int(e)))
    width = raw.size // len(order)
    hidden = raw.reshape(len(order), width)
    flat = []
    for key in order:
        flat.append(key)
    # Scalars per row, in file order.
    counters = {}
    sc = np.zeros((len(order), len(SCALARS)), dtype=np.float32)
    y = np.zeros(len(order), dtype=np.float32)
    for n, key in enumerate(order):
        k = counters.get(key, 0)
        counters[key] = k + 1
        r = rows[key][k]
        v = [r[s] for s in SCALARS]
        v[SCALARS.index("md")] = min(v[SCALARS.index("md")], 10.0)
        v[SCALARS.index("ma")] = 50.0 if v[SCALARS.index("ma")] < 0 else min(v[SCALARS.index("ma")], 50.0)
        sc[n] = v
        y[n] = r["inside"]
        r["_row"] = n
    x = np.concatenate([hidden, sc], axis=1)
    return eps, rows, x, y


def fit(x, y, kind, epochs=300, lr=0.01, l2=1e-4, seed=0):
    rng = np.random.default_rng(seed)
    mu, sd = x.mean(0), x.std(0) + 1e-6
    z = (x - mu) / sd
    n, d = z.shape
    h = 64 if kind == "mlp" else 0
    params = {}
    if h:
        params["w1"] = rng.normal(0, 1 / np.sqrt(d), (d, h)).astype(np.float32)
        params["b1"] = np.zeros(h, np.float32)
        params["w2"] = rng.normal(0, 1 / np.sqrt(h), (h,)).astype(np.float32)
    else:
        params["w2"] = np.zeros(d, np.float32)
    params["b2"] = np.zeros((), np.float32)
    m = {k: np.zeros_like(v) for k, v in params.items()}
    v2 = {k: np.zeros_like(v) for k, v in params.items()}
    batch = 4096
    t = 0
    for ep in range(epochs):
        perm = rng.permutation(n)
        for s in range(0, n, batch):
            idx = perm[s:s + batch]
            zb, yb = z[idx], y[idx]
            if h:
                a = zb @ params["w1"] + params["b1"]
                r = np.maximum(a, 0)
                logit = r @ params["w2"] + params["b2"]
            else:
                logit = zb @ params["w2"] + params["b2"]
            p = 1 / (1 + np.exp(-logit))
            g = (p - yb) / len(idx)
            grads = {"b2": g.sum()}
            if h:
                grads["w2"] = r.T @ g + l2 * params["w2"]
                gr = np.outer(g, params["w2"]) * (a > 0)
                grads["w1"] = zb.T @ gr + l2 * params["w1"]
                grads["b1"] = gr.sum(0)
            else:
                grads["w2"] = zb.T @ g + l2 * params["w2"]
            t += 1
            for k in params:
                m[k] = 0.9 * m[k] + 0.1 * grads[k]
                v2[k] = 0.999 * v2[k] + 0.001 * grads[k] ** 2
                params[k] -= lr * (m[k] / (1 - 0.9 ** t)) / (np.sqrt(v2[k] / (1 - 0.999 ** t)) + 1e-8)
    return mu, sd, params


def predict(model, x):
    mu, sd, params = model
    z = (x - mu) / sd
    if "w1" in params:
        z = np.maximum(z @ params["w1"] + params["b1"], 0)
    return 1 / (1 + np.exp(-(z @ params["w2"] + params["b2"])))


if __name__ == "__main__":
    kind = sys.argv[1]
    fits = [features(p) for p in sys.argv[2].split(",")]
    x = np.concatenate([f[2] for f in fits]); y = np.concatenate([f[3] for f in fits])
    print(f"fit rows {len(y)}, inside {y.mean():.3f}")
    epochs = int(__import__("os").environ.get("EPOCHS", "20"))
    model = fit(x, y, kind, epochs=epochs)
    p = predict(model, x)
    print("fit BCE", float(-(y * np.log(p + 1e-7) + (1 - y) * np.log(1 - p + 1e-7)).mean()))
    for prefix in sys.argv[3:]:
        eps, rows, xc, yc = features(prefix)
        pc = predict(model, xc)
        print(f"== {prefix}: BCE {float(-(yc*np.log(pc+1e-7)+(1-yc)*np.log(1-pc+1e-7)).mean()):.4f}")
        print("shipped", stop_rules.fmt(stop_rules.outcome(eps, rows, lambda r: False)[0])[0])
        for th in (0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 0.97):
            out, added, inside = stop_rules.outcome(eps, rows, lambda r: pc[r["_row"]] >= th)
            print(f"p>={th:<5} {stop_rules.fmt(out)[0]}  added {added} ({inside} inside)")
