#!/usr/bin/env python3
"""Fits the rational tanh of `gpo-runtime` (`src/activation.rs`) and prints its coefficients.

    python3 runtime_nostd/tools/fit_tanh.py     # numpy only; prints the Rust constants

tanh(x) ≈ x·P(x²)/Q(x²) on [0, 8], P and Q of degree 4 with P(0) = Q(0) = 1
(so tanh(x) = x exactly for tiny x). Minimax in absolute error by Lawson's
iteratively reweighted least squares on the linearised residual
x·P − tanh·Q. The coefficients are then rounded to f32; the error that
matters is the f32 evaluation's, measured over every f32 by
`cargo run --release -p gpo-runtime --example activation_error`.
"""
import numpy as np

M, N, C = 4, 4, 8.0


def fit(iters=80):
    x = np.linspace(1e-4, C, 40000)
    t = np.tanh(x)
    z = x * x
    a = np.hstack([np.stack([x * z**k for k in range(1, M + 1)], 1),
                   np.stack([-t * z**k for k in range(1, N + 1)], 1)])
    rhs = t - x
    w = np.ones_like(x)
    qv = np.ones_like(x)
    for _ in range(iters):
        for _ in range(3):
            s = np.sqrt(w) / np.abs(qv)
            sol, *_ = np.linalg.lstsq(a * s[:, None], rhs * s, rcond=None)
            p = np.concatenate([[1.0], sol[:M]])
            q = np.concatenate([[1.0], sol[M:]])
            qv = sum(q[k] * z**k for k in range(N + 1))
        err = np.abs(x * sum(p[k] * z**k for k in range(M + 1)) / qv - t)
        w = np.maximum(w * err / (w * err).sum(), 1e-300)
    return p, q, err.max()


p, q, e = fit()
print(f"// real-valued fit error {e:.3e}")
for name, c in (("P", p), ("Q", q)):
    for k, v in enumerate(c):
        print(f"const TANH_{name}{k}: f32 = {np.float32(v)!r};".replace("np.float32(", "").replace(")", ""))
