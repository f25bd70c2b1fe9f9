"""Quickstart: build the embedded synthetic benchmark, print its statistics, evaluate agents.

    python -m experiments.quickstart [--config small] [--out runs/quickstart]

Prints a Markdown table of the official R2R metrics on val_seen / val_unseen for the random baseline
and the shortest-path oracle (SR = SPL = 1 by construction: a check of the metric pipeline).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp

from vlnjax.agents import baselines
from vlnjax.env import dataset, r2r


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="small", help=f"dataset config: {sorted(dataset.CONFIGS)}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/quickstart", help="where results.md / results.json go")
    args = p.parse_args(argv)

    t0 = time.time()
    ds = dataset.build(args.config, progress=True)
    print(f"## Benchmark `{args.config}` (built/loaded in {time.time() - t0:.1f} s, device {jax.devices()[0].platform})\n")
    print(dataset.stats_markdown(ds.stats()))
    print()

    houses = jax.tree.map(jnp.asarray, ds.houses)
    rows = {}
    for name, agent in baselines.AGENTS.items():
        for split in ("val_seen", "val_unseen"):
            ep = jax.tree.map(jnp.asarray, ds.split(split))
            rows[f"{name} / {split}"] = baselines.evaluate_agent(agent, houses, ep, jax.random.PRNGKey(args.seed))
    table = r2r.markdown_table(rows)
    print("## Results\n")
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.md").write_text(table + "\n")
    (out / "results.json").write_text(json.dumps(rows, indent=1) + "\n")
    print(f"\nwrote {out / 'results.md'} in {time.time() - t0:.1f} s total")
    return rows


if __name__ == "__main__":
    main()
