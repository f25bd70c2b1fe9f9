"""Markdown and JSON presentation of per-split metrics (the tables every CLI and report prints)."""

from __future__ import annotations

import math
import os
from typing import Mapping


from vlnjax import fileio
from vlnjax.train.evaluate import metrics_json  # noqa: F401  (defined beside the evaluator: training writes it too)


def markdown_table(per_split: Mapping[str, Mapping[str, float]], digits: int = 2) -> str:
    """A Markdown table of per-split metrics; rates (SR OSR SPL nDTW SDTW CLS) shown in percent. The count column
    (the metrics' ``episodes`` key) is headed "instructions": the evaluator scores one row per instruction (R2R:
    three per path), unlike the dataset statistics, which count paths."""
    cols = [
        ("episodes", "instructions", False),
        ("TL", "TL (m)", False),
        ("NE", "NE (m)", False),
        ("oracle_error", "oracle err (m)", False),
        ("SR", "SR (%)", True),
        ("OSR", "OSR (%)", True),
        ("SPL", "SPL (%)", True),
        ("nDTW", "nDTW (%)", True),
        ("SDTW", "SDTW (%)", True),
        ("CLS", "CLS (%)", True),
        ("steps", "steps", False),
    ]
    present = [c for c in cols if any(c[0] in d for d in per_split.values())]
    lines = ["| split | " + " | ".join(c[1] for c in present) + " |", "|---|" + "---:|" * len(present)]
    for split, d in per_split.items():
        cells = []
        for key, _, rate in present:
            v = d.get(key, float("nan"))
            if key == "episodes":
                cells.append(str(int(v)))
            elif v is None or not math.isfinite(float(v)):
                cells.append("-")
            else:
                cells.append(f"{100 * v:.{max(digits - 1, 1)}f}" if rate else f"{v:.{digits}f}")
        lines.append(f"| {split} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_metrics_json(path: str | os.PathLike, per_split: Mapping[str, Mapping[str, float]]) -> None:
    """``metrics_json(per_split)`` written atomically (``fileio.write_json``)."""
    fileio.write_json(path, metrics_json(per_split), "metrics JSON", indent=2)


# The columns of the study tables (docs/results.md and the study pages beside it): (metric, header, rate).
RESULT_COLUMNS = (("TL", "TL (m)", False), ("NE", "NE (m)", False), ("oracle_error", "OE (m)", False),
                  ("SR", "SR (%)", True), ("OSR", "OSR (%)", True), ("SPL", "SPL (%)", True), ("nDTW", "nDTW (%)", True),
                  ("SDTW", "SDTW (%)", True), ("CLS", "CLS (%)", True), ("steps", "steps", False))


def mean_std(mean, std, rate: bool) -> str:
    """``mean ± std``: rates (fractions) in percent with 1 decimal, other values with 2; ``-`` for nan/None."""
    if mean is None or not math.isfinite(mean):
        return "-"
    return f"{100 * mean:.1f} ± {100 * std:.1f}" if rate else f"{mean:.2f} ± {std:.2f}"


def agent_table(rows, columns=RESULT_COLUMNS) -> str:
    """A Markdown table of agents over seeds: ``rows`` = [(label, seeds, iterations, {metric: {"mean", "std"}})]
    -> | agent | seeds | iterations | <columns> | with mean ± sample std cells."""
    lines = ["| agent | seeds | iterations | " + " | ".join(c[1] for c in columns) + " |",
             "|---|---:|---:|" + "---:|" * len(columns)]
    for label, seeds, iterations, d in rows:
        cells = [mean_std(d[m]["mean"], d[m]["std"], rate) if m in d else "-" for m, _, rate in columns]
        lines.append(f"| {label} | {seeds or '-'} | {iterations or '-'} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
