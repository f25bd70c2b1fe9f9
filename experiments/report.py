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

