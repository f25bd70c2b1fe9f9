"""Statistics for comparing runs over seeds: Welch's t-test (unequal variances), as the result pages report it.

``welch(a, b)`` compares the per-seed values of two runs (e.g. val_unseen SR of 5 seeds each):

    t   = (mean(a) - mean(b)) / sqrt(s_a^2 / n_a + s_b^2 / n_b)          (s^2: sample variances, ddof 1)
    dof = (s_a^2/n_a + s_b^2/n_b)^2 / ((s_a^2/n_a)^2 / (n_a - 1) + (s_b^2/n_b)^2 / (n_b - 1))   (Welch-Satterthwaite)
    p   = P(|T_dof| >= |t|) = I_{dof / (dof + t^2)}(dof / 2, 1 / 2)      (two-sided; I the regularised incomplete beta)
"""

from __future__ import annotations

import math

import numpy as np
from jax.scipy.special import betainc


def welch(a, b) -> dict:
    """Welch's t-test of ``mean(a) - mean(b)``: {diff, t, dof, p (two-sided), n_a, n_b}. One side may be a single
    value, taken as exact (a deterministic navigator: variance 0), which makes it the one-sample t-test of the other
    side against it (dof n - 1); otherwise >= 2 values per side. Two constant samples give t = 0, p = 1 when their
    means are equal and t = +-inf, p = 0 otherwise."""
    a, b = np.asarray(a, np.float64).ravel(), np.asarray(b, np.float64).ravel()
    if min(a.size, b.size) < 1 or max(a.size, b.size) < 2:
        raise ValueError(f"welch: needs at least 2 values on one side and 1 on the other, got {a.size} and {b.size}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError("welch: the samples must be finite")
    diff = float(a.mean() - b.mean())
    va = a.var(ddof=1) / a.size if a.size > 1 else 0.0
    vb = b.var(ddof=1) / b.size if b.size > 1 else 0.0
    se2 = va + vb
    if se2 == 0.0:
        t = 0.0 if diff == 0.0 else math.copysign(math.inf, diff)
        return dict(diff=diff, t=t, dof=float(a.size + b.size - 2), p=1.0 if diff == 0.0 else 0.0,
                    n_a=int(a.size), n_b=int(b.size))
    t = diff / math.sqrt(se2)
    dof = se2 ** 2 / ((va ** 2 / (a.size - 1) if a.size > 1 else 0.0) + (vb ** 2 / (b.size - 1) if b.size > 1 else 0.0))
    p = float(betainc(dof / 2.0, 0.5, dof / (dof + t * t)))
    return dict(diff=diff, t=float(t), dof=float(dof), p=min(max(p, 0.0), 1.0), n_a=int(a.size), n_b=int(b.size))


def describe(test: dict, scale: float = 100.0, unit: str = " points") -> str:
    """'+2.1 points, Welch's t = 2.35 (dof 7.6), p = 0.048' of a ``welch`` result (diff times ``scale``)."""
    return (f"{test['diff'] * scale:+.1f}{unit}, Welch's t = {test['t']:.2f} (dof {test['dof']:.1f}), "
            f"p = {test['p']:.3g}")
