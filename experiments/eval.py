"""Evaluate a trained agent checkpoint on a split: leaderboard results JSON + the R2R metrics table.

    python -m experiments.eval --checkpoint runs/smna/checkpoints/best --split val_unseen [--out results.json]

``--checkpoint``: a training workdir (its best checkpoint, else the latest), ``<workdir>/checkpoints/<best|latest>``
or ``.../<iteration>``. The data are rebuilt from the saved ``config.json`` (and ``vocab.json``). The results file
is scored by ``r2r.score_results`` from disk, i.e. the same code as ``experiments.r2r_eval``; with several seeds in
one checkpoint, ``--seed-index`` picks the model (default 0). ``--decode`` names the decoding strategy
(``vlnjax.train.decode.DECODERS``: greedy, beam, progress, pragmatic) and ``-o key=value`` sets its options, e.g.

    python -m experiments.eval --checkpoint runs/smna --decode beam -o beam_width=8 -o progress_weight=0.5
    python -m experiments.eval --checkpoint runs/smna --decode progress -o threshold=0.1

The decoder's per-episode extras are averaged into the printed / ``--metrics-out`` metrics (beam search:
``TL_explored``, the length the search walks, besides ``TL`` of the chosen path; progress inference:
``backtracks``; greedy with a room head: ``room_acc``). The checkpoint is verified against the checksums written
with it. Exit status 2 on bad input or a damaged checkpoint (one ``error:`` line naming the file, array or value;
``--debug`` for the traceback).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax

from vlnjax import cli, fileio
from vlnjax.report import tables as tables_lib
from vlnjax.train import checkpoint as ckpt_lib
from vlnjax.train import configs, train
from vlnjax.train import decode as decode_lib
from vlnjax.train import evaluate as eval_lib
from vlnjax.train import pragmatic  # noqa: F401  (registers the 'pragmatic' decoder)


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.eval", description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True, type=cli.nonempty,
                   help="workdir, checkpoints/<best|latest>, or a step folder")
    p.add_argument("--split", nargs="+", default=["val_unseen"], help="split(s) to decode")
    p.add_argument("--out", default=None, type=cli.output_file,
                   help="results JSON (default <workdir>/results/<split>_<decode>.json); "
                        "with several splits, {split} in the name is replaced")
    p.add_argument("--decode", default="greedy", choices=sorted(decode_lib.DECODERS), help="decoding strategy")
    p.add_argument("options", nargs="*", metavar="key=value",
                   help="decoder options, e.g. beam_width=8 progress_weight=0.5 (beam), threshold=0.1 (progress)")
    p.add_argument("-o", "--decode-option", action="append", default=[], help=argparse.SUPPRESS)  # deprecated
    p.add_argument("--seed-index", type=cli.nonneg_int, default=0, help="which seed's model (multi-seed checkpoints)")
    p.add_argument("--batch-size", type=cli.positive_int, default=None,
                   help="episodes per decoding batch (default: config)")
    p.add_argument("--metrics-out", default=None, type=cli.output_file, help="also write the metrics JSON here")
    return p.parse_args(argv)


def evaluate(args) -> int:


    options = decode_lib.parse_options(  # bad options fail before loading
        args.decode, configs.cli_overrides(args.options, args.decode_option, flag="-o"))
    if args.out and len(args.split) > 1 and "{split}" not in args.out:
        raise ValueError(f"--out {args.out}: with several splits ({' '.join(args.split)}) the name must contain "
                         f"{{split}} (e.g. results_{{split}}.json), or each split would overwrite the last")
    cfg, data, fns, agent_cfg, state, meta = train.load_run(args.checkpoint)
    if cfg.model == "speaker":
        raise ValueError(f"--checkpoint {args.checkpoint}: a neural speaker run (it describes routes, it does not "
                         f"navigate): its BLEU evaluations are in its metrics.jsonl / final_metrics.json and "
                         f"results/<split>_speaker.json; use it with --decode pragmatic speaker=<run> or "
                         f"python -m experiments.augment --speaker <run>")
    workdir = ckpt_lib.locate(args.checkpoint)[0]
    s = args.seed_index
    if not 0 <= s < cfg.num_seeds:
        raise ValueError(f"--seed-index {s} out of range: the checkpoint holds {cfg.num_seeds} seed(s) "
                         f"{list(cfg.seeds)}")
    params = jax.tree_util.tree_map(lambda x: x[s : s + 1], state.params)
    policy, env = train.policy_and_env(cfg, fns, agent_cfg)
    eval_fn = eval_lib.make_eval_fn(policy, env, args.decode, **options)
    world = train.make_world(cfg, data, agent_cfg)
    print(f"checkpoint {args.checkpoint}: config {cfg.name!r}, iteration {meta.get('iteration')}, seed {cfg.seeds[s]}, "
          f"decode {args.decode}{' ' + str(options) if options else ''}")
    outs = {}
    for split in args.split:  # every split and output path is checked before the first is decoded
        if split not in data.splits:
            raise ValueError(f"--split {split}: unknown split; the data have {sorted(data.splits)}")
        if args.out:
            outs[split] = Path(args.out.replace("{split}", split) if len(args.split) > 1 else args.out)
        else:
            outs[split] = workdir / "results" / f"{split}_{args.decode}.json"
        fileio.check_output_file(outs[split], "results file")
    per_split = {}
    for split, out in outs.items():
        arrays = data.arrays(split, cfg.blank_language)
        traj, traj_len, extras = eval_lib.decode_split(eval_fn, params, world, arrays,
                                                       args.batch_size or cfg.eval_batch_size, (cfg.seeds[s],),
                                                       return_extras=True)
        eval_lib.write_results(out, data, split, traj[0], traj_len[0])
        scored, report = eval_lib.score_results_file(out, data, split)
        for e in eval_lib.summarize_extras(extras, data.split(split).goal_known):
            scored[split].update(e)
        per_split.update(scored)
        print(f"  {split}: wrote {out} ({data.split(split).size} trajectories; {report['scored'][split]} scored)")
    print()
    print(tables_lib.markdown_table(per_split))
    for split, d in per_split.items():
        extra = {k: v for k, v in d.items() if k in ("TL_explored", "backtracks", "room_acc", "logprob", "score")}
        if extra:
            print(f"  {split}: " + ", ".join(f"{k} {v:.4g}" for k, v in extra.items()))
    if args.metrics_out:
        tables_lib.write_metrics_json(args.metrics_out, per_split)
        print(f"\nwrote {args.metrics_out}")
    return 0


def main(argv=None) -> int:
    return cli.run_main(lambda a: evaluate(parse_args(a)), argv)


if __name__ == "__main__":
    sys.exit(main())
