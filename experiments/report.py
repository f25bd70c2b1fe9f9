"""Shared helpers of the study reports (results, room_aux, sweep): seed statistics and table cells.

(Their command-line error handling is ``vlnjax.cli.run_main``, as for every tool.)"""

from __future__ import annotations

import math

from vlnjax.report import tables


def stats(values) -> tuple[float, float]:
    """Mean and sample std (0 for one value) of the finite values; (nan, nan) for none."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if not v:
        return float("nan"), float("nan")
    m = sum(v) / len(v)
    return m, (math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0)


cell = tables.mean_std  # ``mean ± std`` (rates in percent); one definition, in vlnjax.report.tables


def seed_numbers(per_seed: list) -> dict:
    """[S] metric dicts (``metrics.summarize``) -> {metric: {per_seed, mean, std}}, without ``episodes``."""
    keys = [k for k in per_seed[0] if k != "episodes"]
    out = {}
    for k in keys:
        vals = [float(p[k]) for p in per_seed]
        m, s = stats(vals)
        out[k] = {"per_seed": vals, "mean": m, "std": s}
    return out

