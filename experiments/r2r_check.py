"""Check real R2R-format data: load a connectivity folder and task files, print what is there.

    python -m experiments.r2r_check --connectivity DIR --tasks R2R_train.json R2R_val_seen.json

Prints scans, viewpoints, edges and degree statistics of the graphs, episodes / instructions per task
file, and how many episodes' ``distance`` field equals the geodesic start-goal distance on the graph
within ``--tolerance`` metres (listing the ones that do not, and those whose goal is unknown, each by file, entry,
``path_id`` and scan). Exit status: 0 if everything loads
(with ``--strict``: and every distance matches), 1 on distance mismatches under ``--strict``, 2 on
bad input (one ``error:`` line naming the file, field and value; ``--debug`` for the traceback). A connectivity file
whose ``unobstructed`` matrix is not symmetric is an error (``--allow-asymmetric`` accepts it, counted).
"""

from __future__ import annotations

import sys

import numpy as np

from vlnjax import cli
from vlnjax.env import r2r


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.r2r_check", description=__doc__.split("\n\n")[0])
    p.add_argument("--connectivity", required=True, help="folder of {scan}_connectivity.json files")
    p.add_argument("--tasks", nargs="+", required=True, help="R2R_<split>.json task files")
    p.add_argument("--tolerance", type=cli.nonneg_float, default=0.01, help="metres (default 0.01)")
    p.add_argument("--only-used-scans", action="store_true", help="load only the scans the task files use")
    p.add_argument("--fill-missing-distance", action="store_true",
                   help="accept episodes without 'distance' (use the geodesic)")
    p.add_argument("--list", type=cli.nonneg_int, default=20, help="list at most this many mismatches per file")
    p.add_argument("--strict", action="store_true", help="exit 1 if any distance does not match")
    p.add_argument("--allow-asymmetric", action="store_true",
                   help="accept one-sided 'unobstructed' entries of connectivity files as edges (counted)")
    return p.parse_args(argv)


def check(args) -> int:
    houses, scans, tasks = r2r.load_r2r(
        args.connectivity, args.tasks, only_used_scans=args.only_used_scans,
        fill_missing_distance=args.fill_missing_distance, allow_asymmetric=args.allow_asymmetric,
    )
    nv = np.asarray(scans.num_viewpoints)
    ne = np.asarray(scans.num_edges)
    nexcl = sum(len(x) for x in scans.excluded)
    deg = np.asarray(houses.nbr_mask).sum(-1)[np.asarray(houses.vp_mask)]
    elen = np.asarray(houses.edge_len)[np.asarray(houses.nbr_mask)]
    print(f"connectivity {args.connectivity}")
    print(f"  scans: {len(scans.scans)}")
    print(f"  viewpoints: {int(nv.sum())} (per scan {nv.min()}-{nv.max()}, mean {nv.mean():.1f}; "
          f"{nexcl} with included=false dropped)")
    print(f"  edges: {int(ne.sum())} (degree mean {deg.mean():.2f}, max {deg.max()}; "
          f"edge length mean {elen.mean() if len(elen) else 0:.2f} m)")
    print(f"  padded to V={houses.max_viewpoints} viewpoints, K={houses.max_neighbours} neighbours")
    dist = np.asarray(houses.dist)
    reach = np.isfinite(dist) & np.asarray(houses.vp_mask)[:, :, None] & np.asarray(houses.vp_mask)[:, None, :]
    disconnected = [s for h, s in enumerate(scans.scans) if reach[h].sum() != nv[h] ** 2]
    if disconnected:
        print(f"  scans whose graph is not connected: {len(disconnected)} ({', '.join(disconnected[:10])})")
    mismatched_total = 0
    for t in tasks:
        ep = t.episodes
        known = t.goal_known
        plen = np.asarray(ep.path_len)
        print(f"tasks {t.file} (split {t.split})")
        print(f"  episodes: {t.size}, instructions: {t.num_instructions}, scans used: {len(set(t.scans))}")
        if known.any():
            print(f"  path length: {plen[known].min()}-{plen[known].max()} nodes (mean {plen[known].mean():.2f})")
        unknown = np.nonzero(~known)[0]
        if len(unknown):
            every = " (every one: a test split, whose paths hold only the start)" if len(unknown) == t.size else ""
            print(f"  episodes with unknown goal (start-only path, not scored): {len(unknown)}{every}")
            for i in unknown[: args.list if not every else 0]:
                d = float(np.asarray(ep.distance)[i])
                why = "no 'distance'" if not np.isfinite(d) else f"'distance' {d:.3f} m"
                print(f"    {t.file}: entry {i} (path_id {t.path_ids[i]}, scan {t.scans[i]}): 'path' has one viewpoint "
                      f"and {why}: goal unknown")
            if len(unknown) > args.list and not every:
                print(f"    ... and {len(unknown) - args.list} more")
        h, s, g = np.asarray(ep.house), np.asarray(ep.start), np.asarray(ep.goal)
        idx = np.nonzero(known)[0]
        geo = dist[h[idx], s[idx], g[idx]]
        fd = np.asarray(ep.distance)[idx]
        ok = np.abs(fd - geo) <= args.tolerance
        if len(idx):
            print(f"  distance == geodesic start-goal distance (within {args.tolerance} m): {int(ok.sum())} / {len(idx)}")
        bad = idx[~ok]
        mismatched_total += len(bad)
        for i, d_file, d_geo in list(zip(bad, fd[~ok], geo[~ok]))[: args.list]:
            print(f"    {t.file}: entry {i} (path_id {t.path_ids[i]}, scan {t.scans[i]}): distance {d_file:.3f} m, "
                  f"geodesic {d_geo:.3f} m")
        if len(bad) > args.list:
            print(f"    ... and {len(bad) - args.list} more")
    return 1 if (args.strict and mismatched_total) else 0


def main(argv=None) -> int:
    return cli.run_main(lambda a: check(parse_args(a)), argv)


if __name__ == "__main__":
    sys.exit(main())
