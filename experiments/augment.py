"""Augmented training data: new shortest paths in the train houses, described by a trained neural speaker.

    python -m experiments.augment --speaker runs/speaker --paths 12000 --out runs/aug/R2R_aug.json \\
        [--envdrop 0.4] [--decode greedy|sample] [--temperature 1.0] [--seed 0] [--connectivity DIR]
    python -m experiments.train --config follower aug_tasks=runs/aug/R2R_aug.json        # train + augmented

``--speaker``: a run of ``python -m experiments.train --config speaker`` (workdir or checkpoint); the data are its
benchmark (rebuilt from its config). Paths: start-goal pairs of the train houses not used by train / val_seen, with
the train split's (hops, distance) distribution and share per house (``vlnjax.train.augment.sample_paths``), one
instruction each. ``--envdrop RATE``: environmental dropout (EnvDrop): the speaker describes each path through a
feature-channel mask of its own (the same for every view of the house), stored in the entry as
``feature_dropout: {rate, seed}`` so the follower trains through the same mask. ``--connectivity DIR`` (synthetic
benchmarks): also export the houses' connectivity graphs there, under the task file's scan names, so that

    python -m experiments.r2r_check --connectivity DIR --tasks runs/aug/R2R_aug.json --strict

checks every path (ids, edges, distances = geodesics). Exit status 2 on bad input (one ``error:`` line).
"""

from __future__ import annotations

import argparse
import sys

import jax
import numpy as np
from tqdm.auto import tqdm

from vlnjax import cli
from vlnjax.env import r2r
from vlnjax.env.language import bleu
from vlnjax.train import augment
from vlnjax.train import neural_speaker as NS
from vlnjax.train import train as T


def generate(speaker_run, n: int, out, envdrop: float = 0.0, sample: bool = False, temperature: float = 1.0,
             seed: int = 0, seed_index: int = 0, connectivity=None, data=None, batch_size: int = 256,
             progress: bool = True) -> dict:
    """Sample, describe and write ``n`` augmented paths; returns {"file", "paths", "train", "instructions"}."""
    cfg, data, fns, agent_cfg, state, _ = T.load_run(speaker_run, data=data)
    if not NS.is_speaker(cfg):
        raise ValueError(f"--speaker {speaker_run}: not a neural speaker run (model={cfg.model!r}); train one with "
                         f"python -m experiments.train --config speaker")
    if not 0 <= seed_index < cfg.num_seeds:
        raise ValueError(f"--seed-index {seed_index}: the run has {cfg.num_seeds} seed(s)")
    params = jax.tree_util.tree_map(lambda x: x[seed_index: seed_index + 1], state.params)
    env, world = T.make_env(cfg, agent_cfg), T.make_world(cfg, data, agent_cfg)
    eps = augment.sample_paths(data, n, np.random.default_rng(np.random.SeedSequence((seed, 7))))
    bar = (lambda it: tqdm(it, desc="describing paths", unit="batch", leave=False)) if progress else None
    texts, drop = augment.label(fns.model, params, env, world, data, eps, envdrop=envdrop, sample=sample,
                                temperature=temperature, seed=seed, batch_size=batch_size, progress=bar)
    augment.write_aug(out, data, eps, texts, drop)
    if connectivity:
        if data.source != "synthetic":
            raise ValueError("--connectivity exports synthetic houses; with real R2R data use your connectivity folder")
        r2r.export_connectivity(data.houses, connectivity, data.scans)
    return {"file": str(out), "paths": augment.path_stats(eps),
            "train": augment.path_stats(data.split("train").tasks.episodes),
            "instructions": bleu.instruction_stats(texts), "envdrop": envdrop, "sample": sample,
            "examples": texts[:3]}


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.augment", description=__doc__.split("\n\n")[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--speaker", required=True, type=cli.nonempty, help="neural speaker run (workdir or checkpoint)")
    p.add_argument("--paths", type=cli.positive_int, default=12000, help="augmented paths (default 12000)")
    p.add_argument("--out", required=True, type=cli.output_file, help="the R2R task file to write")
    p.add_argument("--envdrop", type=cli.number(0.0, 1.0, hi_open=True), default=0.0,
                   help="environmental dropout rate (0 = off)")
    p.add_argument("--decode", choices=("greedy", "sample"), default="greedy")
    p.add_argument("--temperature", type=cli.number(0.0, lo_open=True), default=1.0, help="sampling temperature")
    p.add_argument("--seed", type=cli.nonneg_int, default=0, help="paths, masks and sampling")
    p.add_argument("--seed-index", type=cli.nonneg_int, default=0, help="which seed of the speaker run")
    p.add_argument("--connectivity", default=None, type=cli.output_dir,
                   help="also export the houses' connectivity here (for r2r_check)")
    p.add_argument("--no-progress", action="store_true")
    return p.parse_args(argv)


def main(argv=None) -> int:
    return cli.run_main(_main, argv)


def _main(argv) -> int:
    a = parse_args(argv)
    res = generate(a.speaker, a.paths, a.out, a.envdrop, a.decode == "sample", a.temperature, a.seed, a.seed_index,
                   a.connectivity, progress=not a.no_progress)
    p, t, ins = res["paths"], res["train"], res["instructions"]
    print(f"wrote {res['file']}: {p['paths']} paths, hops {p['hops_mean']:.2f} ({p['hops_min']}-{p['hops_max']}; "
          f"train {t['hops_mean']:.2f}), metres {p['metres_mean']:.2f} (train {t['metres_mean']:.2f}); "
          f"{ins['words_mean']:.1f} words per instruction, vocabulary {ins['vocabulary']}"
          f"{f'; environmental dropout {a.envdrop}' if a.envdrop else ''}")
    for e in res["examples"]:
        print(f"  {e}")
    if a.connectivity:
        print(f"connectivity: {a.connectivity} (python -m experiments.r2r_check --connectivity {a.connectivity} "
              f"--tasks {res['file']} --strict)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
