"""Shared benchmark plumbing: timing, device labels, the docs/benchmarks.{json,md} record."""

from __future__ import annotations

import datetime as _dt
import os
import platform
import statistics
import time
from pathlib import Path

import jax

from vlnjax import fileio

DOCS = Path(__file__).resolve().parents[2] / "docs"


def device_label() -> str:
    d = jax.devices()[0]
    if d.platform == "cpu":

        return f"cpu ({os.cpu_count()} cores, {platform.processor() or platform.machine()})"
    return getattr(d, "device_kind", d.platform)


def time_fn(fn, *args, repeats: int = 5, min_time: float = 0.0):
    """Median wall-clock seconds of ``fn(*args)`` (blocked until ready) after one warm-up call."""
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
        if min_time and sum(times) > min_time and len(times) >= 3:
            break
    return statistics.median(times)


def row(name, device, batch, value, unit, ratio=None, **extra):
    r = {"name": name, "device": device, "batch": batch, "value": float(value), "unit": unit,
         "ratio_to_reference": None if ratio is None else float(ratio),
         "date": _dt.date.today().isoformat()}
    r.update(extra)
    return r


class RowLog(list):
    """The rows of one run, written to ``path`` (JSON, atomically) after every ``add``: a run stopped at its time limit
    keeps every row measured before the stop."""

    def __init__(self, path=None, rows=()):
        super().__init__(rows)
        self.path = path

    def add(self, r: dict) -> dict:
        self.append(r)
        self.save()
        return r

    def save(self) -> None:
        if self.path:
            fileio.write_json(self.path, list(self), "benchmark JSON", indent=1)


def record(rows: list[dict], docs: Path = DOCS) -> None:
    """Merge rows into docs/benchmarks.json (replacing same name/device/batch) and rewrite the table."""
    docs.mkdir(parents=True, exist_ok=True)
    path = docs / "benchmarks.json"
    old = fileio.read_json(path, "benchmark table") if path.exists() else []
    keyf = lambda r: (r["name"], r["device"], r["batch"])
    new_keys = {keyf(r) for r in rows}
    merged = [r for r in old if keyf(r) not in new_keys] + rows
    merged.sort(key=lambda r: (r["name"], r["device"], r["batch"] or 0))
    fileio.write_json(path, merged, "benchmark table", indent=1)
    write_markdown(merged, docs)


def _fmt(v):
    if v is None:
        return ""
    a = abs(v)
    if a >= 1e9:
        return f"{v / 1e9:.2f} G"
    if a >= 1e6:
        return f"{v / 1e6:.2f} M"
    if a >= 1e3:
        return f"{v / 1e3:.1f} k"
    return f"{v:.3g}"


def write_markdown(rows: list[dict], docs: Path = DOCS) -> None:
    md = docs / "benchmarks.md"
    head = ""
    if md.exists():
        text = fileio.read_text(md, "benchmark table")
        marker = "<!-- table -->"
        head = text.split(marker)[0] if marker in text else ""
    if not head:
        head = "# Benchmarks\n\nRegenerate with `python -m experiments.bench <suite>`; rows also in `benchmarks.json`.\n\n"
    lines = ["<!-- table -->", "", "| benchmark | device | batch | value | unit | x plain reference | date | notes |",
             "|---|---|---:|---:|---|---:|---|---|"]
    for r in rows:
        ratio = "" if r.get("ratio_to_reference") is None else f"{r['ratio_to_reference']:.0f}x" if r["ratio_to_reference"] >= 10 else f"{r['ratio_to_reference']:.2f}x"
        lines.append(f"| {r['name']} | {r['device']} | {r['batch'] if r['batch'] is not None else ''} | {_fmt(r['value'])} | "
                     f"{r['unit']} | {ratio} | {r.get('date', '')} | {r.get('notes', '')} |")
    fileio.write_text(md, head + "\n".join(lines) + "\n", "benchmark table")
