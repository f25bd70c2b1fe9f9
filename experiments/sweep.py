"""Hyper-parameter sweep: train every point of a grid, rank the points by val_seen SPL (mean +- std over seeds).

    python -m experiments.sweep --config smna --grid lr=1e-4,3e-4 model.hidden=256,512 --seeds 3 \\
        [--set iterations=2000 batch_size=32 ...] [--workdir runs/sweep_smna]

``--grid key=v1,v2,...`` (one or more): the cartesian product of the values is the set of points; keys are any
``TrainConfig`` field or ``model.<field>`` (as ``experiments.train`` overrides). A value that is itself a list
(``eval_splits``) separates its items with ``;``. ``--set key=value``: overrides shared by every point. ``--seeds N``
trains seeds 0..N-1 of each point together (``jax.vmap`` inside one program, ``train_and_evaluate``); ``seeds`` may
not be a grid key. Every point is a normal training run in ``workdir/<point>/`` (rerunning the sweep resumes or
reuses them). Writes ``workdir/sweep.md`` (the table, best first, metrics of the final evaluation with greedy
decoding; std is the sample standard deviation over seeds) and ``workdir/sweep.json`` (per-seed numbers).
Exit status 2 on a bad grid or config. The ranking split is the points' ``select_split`` (default ``val_seen``: the
grid is tuned on a split the agents are not scored on; ``--set select_split=val_unseen`` only when that is meant).

Points that differ only in fields outside the compiled program (``iterations``, ``eval_every``, ...) share one
compiled training step; any other field (``lr``, model sizes, ...) compiles its own.
"""

from __future__ import annotations

import argparse
import itertools
import math
import re
import sys
import time
from pathlib import Path

from experiments.report import cell, seed_numbers
from vlnjax import cli, fileio
from vlnjax.train import configs
from vlnjax.train import train as T

COLUMNS = (("SPL", True), ("SR", True), ("NE", False), ("TL", False), ("nDTW", True))  # of the ranking split
OTHER_COLUMNS = (("SPL", True), ("SR", True))  # of the other evaluated splits


def parse_grid(items) -> list[tuple[str, list[str]]]:
    """``["lr=1e-4,1e-3", "model.hidden=64,128"]`` -> ``[("lr", ["1e-4", "1e-3"]), ("model.hidden", [...])]``."""
    grid, seen = [], set()
    for item in items:
        if "=" not in item:
            raise ValueError(f"--grid {item!r}: expected key=v1,v2,... (e.g. lr=1e-4,3e-4)")
        key, values = (s.strip() for s in item.split("=", 1))
        vals = [v.strip().replace(";", ",") for v in values.split(",") if v.strip()]
        if not key or not vals:
            raise ValueError(f"--grid {item!r}: needs a key and at least one value")
        if key == "seeds":
            raise ValueError("--grid seeds=...: seeds are not a hyper-parameter; use --seeds N (vmapped in each point)")
        if key in seen:
            raise ValueError(f"--grid: key {key!r} given twice")
        seen.add(key)
        grid.append((key, vals))
    if not grid:
        raise ValueError("--grid: give at least one key=v1,v2,...")
    return grid


def grid_points(grid) -> list[list[str]]:
    """The cartesian product as lists of ``key=value`` overrides."""
    keys = [k for k, _ in grid]
    return [[f"{k}={v}" for k, v in zip(keys, combo)] for combo in itertools.product(*[v for _, v in grid])]


def point_name(overrides) -> str:
    """A folder name for a point: ``lr=0.001 model.hidden=64`` -> ``lr-0.001_model.hidden-64``."""
    name = "_".join(o.replace("=", "-") for o in overrides)
    return re.sub(r"[^A-Za-z0-9._+-]", "-", name) or "default"


def _data_key(cfg):
    return (cfg.dataset, cfg.features, cfg.r2r_connectivity, tuple(cfg.r2r_tasks), cfg.r2r_features)


def build_point_configs(config: str, grid, seeds: int, fixed=()) -> list[tuple[list[str], object]]:
    """(overrides, TrainConfig) of every point, all validated before anything trains."""

    if not isinstance(seeds, int) or seeds < 1:
        raise configs.ConfigError(f"--seeds must be a positive int, got {seeds!r}")
    out = []
    for ov in grid_points(grid):
        cfg = configs.get_config(config, list(fixed) + ov + ["seeds=" + ",".join(str(s) for s in range(seeds))])
        if not cfg.eval_every:
            cfg = configs.apply_overrides(cfg, [f"eval_every={cfg.iterations}"])  # the final evaluation ranks it
        cfg = configs.apply_overrides(cfg, [f"name={config}@{point_name(ov)}"])
        out.append((ov, cfg))
    return out


def run_sweep(config: str, grid, seeds: int = 1, workdir=None, fixed=(), data=None, progress: bool = True) -> list:
    """Train every point (``train_and_evaluate`` in ``workdir/<point>``) and return the rows, best first.

    ``data``: a prebuilt NavData for every point (tests); otherwise one is built per distinct data config."""

    t0 = time.time()
    points = build_point_configs(config, grid, seeds, fixed)
    workdir = Path(workdir or Path("runs") / f"sweep_{config}")
    workdir.mkdir(parents=True, exist_ok=True)
    datas, rows = {}, []
    for i, (ov, cfg) in enumerate(points):
        print(f"[sweep {i + 1}/{len(points)}] {' '.join(ov)} (seeds {list(cfg.seeds)}, {cfg.iterations} iterations)")
        d = data
        if d is None:
            k = _data_key(cfg)
            if k not in datas:
                datas[k] = T.build_data(cfg, progress=progress)
            d = datas[k]
        t = time.time()
        out = T.train_and_evaluate(cfg, workdir / point_name(ov), data=d, progress=progress)
        evals = out["final_eval"]
        if evals is None:  # the run was already complete: evaluate its final state
            evals = T.evaluate_run(cfg, d, out["state"].params)
        row = {"point": ov, "name": point_name(ov), "workdir": str(workdir / point_name(ov)), "seeds": list(cfg.seeds),
               "iterations": int(out["iterations"]), "wall_s": time.time() - t, "splits": {}}
        for split, res in evals.items():
            num = seed_numbers(res.per_seed)
            row["splits"][split] = {
                "per_seed": {k: v["per_seed"] for k, v in num.items()},
                "mean": {k: v["mean"] for k, v in num.items()},
                "std": {k: v["std"] for k, v in num.items()},
                "episodes": int(res.per_seed[0]["episodes"]),
            }
        rows.append(row)
    rank = points[0][1].select_split  # one of every point's eval_splits (TrainConfig checks it)
    def spl(r):
        v = r["splits"][rank]["mean"]["SPL"]
        return v if math.isfinite(v) else -math.inf

    rows.sort(key=spl, reverse=True)  # stable: ties keep the grid order
    total = time.time() - t0
    fileio.write_text(workdir / "sweep.md", markdown(config, grid, rows, rank, seeds, fixed, total),
                      "sweep table")
    fileio.write_json(workdir / "sweep.json", {"config": config, "grid": grid, "fixed": list(fixed), "seeds": seeds,
                                               "rank_split": rank, "wall_s": total, "rows": rows},
                      "sweep JSON", newline=False, indent=1, default=float)
    return rows


def markdown(config, grid, rows, rank_split, seeds, fixed, wall_s) -> str:
    splits = [rank_split] + [s for s in rows[0]["splits"] if s != rank_split]
    head = ["rank", "point"]
    cols = {s: [(m, rate) for m, rate in (COLUMNS if s == rank_split else OTHER_COLUMNS)
                if m in rows[0]["splits"][s]["mean"]] for s in splits}
    for s in splits:
        head += [f"{s} {m}{' (%)' if rate else ' (m)'}" for m, rate in cols[s]]
    head += ["iterations", "wall (s)"]
    axes = ", ".join(f"`{k}` in {{{', '.join(v)}}}" for k, v in grid)
    lines = [
        f"# Sweep: `{config}`",
        "",
        f"Grid: {axes}; fixed: "
        f"{' '.join(f'`{o}`' for o in fixed) or 'none'}; {seeds} seed(s) per point (vmapped), "
        f"ranked by {rank_split} SPL. Cells: mean ± sample std over seeds, final evaluation, greedy decoding. "
        f"{time.strftime('%Y-%m-%d %H:%M')}, total wall-clock {wall_s:.0f} s.",
        "",
        "| " + " | ".join(head) + " |",
        "|---:|---|" + "---:|" * (len(head) - 2),
    ]
    for i, r in enumerate(rows):
        cells = [str(i + 1), "`" + " ".join(r["point"]) + "`"]
        for s in splits:
            d = r["splits"].get(s)
            cells += [cell(d["mean"][m], d["std"][m], rate) if d else "-" for m, rate in cols[s]]
        cells += [str(r["iterations"]), f"{r['wall_s']:.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.sweep", description=__doc__.split("\n\n")[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--config", required=True, help="named config (python -m experiments.train --list)")
    p.add_argument("--grid", nargs="+", required=True, metavar="KEY=V1,V2", help="grid axes")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides shared by every point")
    p.add_argument("--set", nargs="*", default=[], help=argparse.SUPPRESS)  # deprecated spelling
    p.add_argument("--seeds", type=cli.positive_int, default=1, help="seeds per point, trained together (default 1)")
    p.add_argument("--workdir", default=None, type=cli.output_dir, help="sweep folder (default runs/sweep_<config>)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p.parse_args(argv)


def main(argv=None) -> int:
    return cli.run_main(_main, argv)


def _main(argv) -> int:
    args = parse_args(argv)
    rows = run_sweep(args.config, parse_grid(args.grid), args.seeds, args.workdir,
                     configs.cli_overrides(args.overrides, args.set), progress=not args.no_progress)
    workdir = Path(args.workdir or Path("runs") / f"sweep_{args.config}")
    print()
    print((workdir / "sweep.md").read_text())
    print(f"wrote {workdir / 'sweep.md'} and {workdir / 'sweep.json'} ({len(rows)} points)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
