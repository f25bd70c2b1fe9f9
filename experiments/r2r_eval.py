"""Score an R2R leaderboard results file, as the official R2R evaluation.

    python -m experiments.r2r_eval --connectivity DIR --tasks R2R_val_seen.json R2R_val_unseen.json \
        --results submission.json --out metrics.json

Metrics per split (split name from the task file name ``R2R_<split>.json``): TL, NE, SR (NE < 3 m,
strict), OSR, SPL = S * l / max(p, l, 0.01), oracle error, steps, nDTW, SDTW, CLS, all on geodesic
distances of the connectivity graph. Trajectory entries that repeat the previous viewpoint are
heading-only moves. Prints a Markdown table (rates in percent) and writes JSON
``{split: {TL, NE, SR, OSR, SPL, oracle_error, steps, nDTW, SDTW, CLS, episodes}}`` (rates as fractions).

Every instruction of the task files must have a trajectory and every trajectory must belong to a task
file; ``--allow-missing`` / ``--allow-extra`` relax this (the counts are reported). Episodes whose goal
is unknown (test split) are checked but not scored. A connectivity file whose ``unobstructed`` matrix is not
symmetric is an error, as in the official loader; ``--allow-asymmetric`` accepts one-sided entries as edges (the
count is printed). Exit status 2 on bad input (one ``error:`` line naming the file, field and value; ``--debug``
for the traceback).
"""

from __future__ import annotations

import sys

from vlnjax import cli
from vlnjax.env import r2r
from vlnjax.report import tables as tables_lib


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.r2r_eval", description=__doc__.split("\n\n")[0])
    p.add_argument("--connectivity", required=True, help="folder of {scan}_connectivity.json files")
    p.add_argument("--tasks", nargs="+", required=True, help="R2R_<split>.json task files")
    p.add_argument("--results", required=True, help="leaderboard results JSON")
    p.add_argument("--out", default=None, type=cli.output_file, help="write the metrics JSON here")
    p.add_argument("--success-radius", type=cli.positive_float, default=3.0, help="metres (default 3.0, official)")
    p.add_argument("--allow-missing", action="store_true", help="score only the instr_ids present (reported)")
    p.add_argument("--allow-extra", action="store_true", help="ignore instr_ids that are in no task file (reported)")
    p.add_argument("--only-used-scans", action="store_true", help="load only the scans the task files use")
    p.add_argument("--fill-missing-distance", action="store_true",
                   help="accept episodes without 'distance' (use the geodesic)")
    p.add_argument("--allow-asymmetric", action="store_true",
                   help="accept one-sided 'unobstructed' entries of connectivity files as edges (counted)")
    return p.parse_args(argv)


def evaluate(args) -> int:
    r2r.check_task_files(args.tasks)
    results = r2r.read_results(args.results)  # validate the results file before the (slower) graph load
    houses, scans, tasks = r2r.load_r2r(
        args.connectivity, args.tasks, only_used_scans=args.only_used_scans,
        fill_missing_distance=args.fill_missing_distance, allow_asymmetric=args.allow_asymmetric,
    )
    per_split, report = r2r.score_results(
        results, tasks, houses, scans, success_radius=args.success_radius,
        allow_missing=args.allow_missing, allow_extra=args.allow_extra, results_file=args.results,
    )
    print(f"results {args.results}: {len(results)} trajectories")
    for t in tasks:
        miss = report["missing"][t.split]
        line = f"  {t.split}: {report['scored'][t.split]} of {t.num_instructions} instructions scored"
        if miss:
            line += f"; missing {len(miss)} instr_id(s): {', '.join(miss[:10])}{' ...' if len(miss) > 10 else ''}"
        if report["unknown_goal"][t.split]:
            line += f"; {report['unknown_goal'][t.split]} with unknown goal not scored"
        print(line)
    if report["extra"]:
        ex = report["extra"]
        print(f"  ignored {len(ex)} instr_id(s) in no task file: {', '.join(ex[:10])}{' ...' if len(ex) > 10 else ''}")
    print()
    print(tables_lib.markdown_table(per_split))
    if args.out:
        tables_lib.write_metrics_json(args.out, per_split)
        print(f"\nwrote {args.out}")
    return 0


def main(argv=None) -> int:
    return cli.run_main(lambda a: evaluate(parse_args(a)), argv)


if __name__ == "__main__":
    sys.exit(main())
