"""Shared helpers of the study reports (results, room_aux, sweep): seed statistics and table cells.

(Their command-line error handling is ``vlnjax.cli.run_main``, as for every tool.)"""

from __future__ import annotations

import math


def stats(values) -> tuple[float, float]:
    """Mean and sample std (0 for one value) of the finite values; (nan, nan) for none."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if not v:
        return float("nan"), float("nan")
    m = sum(v) / len(v)
    return m, (math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0)


def cell(mean, std, rate: bool) -> str:
    """``mean ± std``: rates (fractions) in percent with 1 decimal, other values with 2; ``-`` for nan/None."""
    if mean is None or not math.isfinite(mean):
        return "-"
    return f"{100 * mean:.1f} ± {100 * std:.1f}" if rate else f"{mean:.2f} ± {std:.2f}"


def seed_numbers(per_seed: list) -> dict:
    """[S] metric dicts (``metrics.summarize``) -> {metric: {per_seed, mean, std}}, without ``episodes``."""
    keys = [k for k in per_seed[0] if k != "episodes"]
    out = {}
    for k in keys:
        vals = [float(p[k]) for p in per_seed]
        m, s = stats(vals)
        out[k] = {"per_seed": vals, "mean": m, "std": s}
    return out


def _betacf(a: float, b: float, x: float, eps: float = 1e-14, iters: int = 500) -> float:
    """The continued fraction of the regularised incomplete beta function (modified Lentz evaluation)."""
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, iters + 1):
        for num in (m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
                    -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1.0) < eps:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """Regularised incomplete beta I_x(a, b) for a, b > 0, x in [0, 1]."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def t_two_sided_p(t: float, df: float) -> float:
    """Two-sided p-value of Student's t with ``df`` degrees of freedom: P(|T| >= |t|) = I_{df/(df+t^2)}(df/2, 1/2)."""
    if not (math.isfinite(t) and math.isfinite(df)) or df <= 0:
        return float("nan")
    return betainc(df / 2.0, 0.5, df / (df + t * t))


def welch_t(a, b) -> dict:
    """Welch's unequal-variance t-test of mean(a) - mean(b): {"t", "df", "p" (two-sided), "diff"}; nan where a side
    has fewer than 2 values or both have zero variance."""
    a = [float(x) for x in a if x is not None and math.isfinite(float(x))]
    b = [float(x) for x in b if x is not None and math.isfinite(float(x))]
    nan = float("nan")
    if len(a) < 2 or len(b) < 2:
        return {"t": nan, "df": nan, "p": nan, "diff": nan if not a or not b else stats(a)[0] - stats(b)[0]}
    (ma, sa), (mb, sb) = stats(a), stats(b)
    va, vb = sa * sa / len(a), sb * sb / len(b)
    if va + vb == 0:
        return {"t": nan, "df": nan, "p": nan, "diff": ma - mb}
    t = (ma - mb) / math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va * va / (len(a) - 1) + vb * vb / (len(b) - 1))
    return {"t": t, "df": df, "p": t_two_sided_p(t, df), "diff": ma - mb}
