"""The interactive web viewer: explore a house, walk it yourself, replay an agent's episode step by step.

    python -m experiments.viewer                                   # http://127.0.0.1:8765/ on the tiny dataset
    python -m experiments.viewer --dataset small tiny --port 8000
    python -m experiments.viewer --results runs/smna/results/val_unseen_greedy.json --dataset small
    python -m experiments.viewer --checkpoint runs/smna            # live rollouts of a trained agent (its dataset)
    python -m experiments.viewer --export out/ 48_0 --source tier3  # HTML + GIF (+ MP4 with ffmpeg) of one episode
    python -m experiments.viewer --export out/ 48_0 --source oracle --robot

Serves one page (plain HTML / CSS / JavaScript from ``vlnjax/viewer/static``, nothing fetched from the network) from
the standard library's threaded HTTP server, bound to 127.0.0.1 unless ``--host`` says otherwise; prints the URL.

``--dataset``: the synthetic dataset configs the picker offers (built and cached on first use; default the
checkpoint's dataset, else ``tiny``; the first one is the one ``--results`` and ``--export`` refer to). ``--results FILE``: a leaderboard results file of that dataset, checked
at start by the same code and with the same messages as ``experiments.r2r_eval`` (``--allow-missing`` /
``--allow-extra`` as there; the splits are those its instr_ids belong to, or ``--split``). ``--checkpoint DIR``: a
training workdir or checkpoint (as ``experiments.eval``); its dataset is offered with its own vocabulary. Tier 1,
tier 3 (symbolic encoder) and the shortest-path oracle are always offered as live replay sources; ``--robot`` makes
the robot the default for replays (panoramic agents drive to each chosen neighbour on the MJX robot).

``--export DIR EPISODE``: no server; writes ``DIR/<EPISODE>_<source>.html`` (self-contained), ``.gif`` and, when
``ffmpeg`` is installed, ``.mp4`` of the episode (``--source``: results / checkpoint / tier1 / tier3 / oracle;
default the results file, else the checkpoint, else tier 1). Exit status 2 on bad input (one ``error:`` line).
"""

from __future__ import annotations

import sys
import threading

from vlnjax import cli
from vlnjax.env import r2r
from vlnjax.report import tables as tables_lib
from vlnjax.viewer import agents as agents_lib
from vlnjax.viewer import catalog as catalog_lib
from vlnjax.viewer import export as export_lib
from vlnjax.viewer import server as server_lib

DEFAULT_PORT = 8765


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.viewer", description=__doc__.split("\n\n")[0])
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=cli.number(0, 65535, integer=True), default=DEFAULT_PORT,
                   help=f"port (default {DEFAULT_PORT}; 0 picks a free one)")
    p.add_argument("--dataset", nargs="+", default=None, metavar="NAME",
                   help="synthetic dataset configs to offer (default: the checkpoint's, else tiny); the first is the "
                        "one --results and --export refer to")
    p.add_argument("--results", default=None, type=cli.nonempty, help="a leaderboard results JSON to replay")
    p.add_argument("--split", default=None, help="the results file's split (default: from its instr_ids)")
    p.add_argument("--allow-missing", action="store_true", help="as r2r_eval: accept a results file missing ids")
    p.add_argument("--allow-extra", action="store_true", help="as r2r_eval: ignore ids in no split")
    p.add_argument("--checkpoint", default=None, type=cli.nonempty, help="a training workdir or checkpoint")
    p.add_argument("--seed-index", type=cli.nonneg_int, default=0, help="which seed's model (multi-seed checkpoints)")
    p.add_argument("--robot", action="store_true", help="replays run on the MJX robot by default")
    p.add_argument("--sharp", action="store_true", help="first-person views at 320 x 240 by default (else 160 x 120)")
    p.add_argument("--source", default=None, choices=("results",) + agents_lib.AGENT_KEYS,
                   help="the replay source selected at start and used by --export")
    p.add_argument("--export", nargs=2, metavar=("DIR", "EPISODE"), default=None,
                   help="write DIR/<EPISODE>_<source>.html/.gif/.mp4 of one episode (an instr_id) and exit")
    p.add_argument("--screenshot", default=None, type=cli.output_file, metavar="PNG",
                   help="no server left running: open the page in headless Chromium, step the replay, save a PNG")
    p.add_argument("--screenshot-steps", type=cli.nonneg_int, default=3, help="replay steps before --screenshot")
    p.add_argument("--verbose", action="store_true", help="log every request")
    return p.parse_args(argv)


def _check_datasets(names):
    from vlnjax.env.world import dataset as dataset_lib

    for n in names:
        if n not in dataset_lib.CONFIGS:
            raise ValueError(f"--dataset {n}: not a synthetic dataset config; choose from {', '.join(dataset_lib.CONFIGS)}")


def load_results(path: str, ds, split=None, allow_missing=False, allow_extra=False) -> server_lib.Results:
    """Read and check a results file exactly as ``experiments.r2r_eval`` does (``r2r.read_results`` then
    ``r2r.score_results`` against the splits its ids belong to); prints its scores."""
    results = r2r.read_results(path)
    if split is not None:
        if split not in ds.data.splits:
            raise ValueError(f"--split {split}: unknown split of dataset {ds.name!r} ({', '.join(ds.data.splits)})")
        splits = [split]
    else:
        splits = [s for s, rows in ds.rows.items() if any(iid in rows for iid in results)] or list(ds.rows)
    tasks = [ds.data.split(s).tasks for s in splits]
    per_split, report = r2r.score_results(results, tasks, ds.data.houses, ds.data.scans, allow_missing=allow_missing,
                                          allow_extra=allow_extra, results_file=path)
    print(f"results {path}: {len(results)} trajectories of {ds.name} {', '.join(splits)}")
    print(tables_lib.markdown_table(per_split))
    return server_lib.Results(path, ds.name, results, splits)


def build_app(args):
    """(App, the dataset of --results / --export) from the parsed arguments."""
    names = list(args.dataset or [])
    _check_datasets(names)
    agents = {"tier1": agents_lib.Tier1Agent(), "tier3": agents_lib.Tier3Agent(), "oracle": agents_lib.OracleAgent()}
    preloaded = {}
    if args.checkpoint:
        ck = agents_lib.CheckpointAgent(args.checkpoint, args.seed_index)
        agents = {"checkpoint": ck, **agents}
        preloaded[ck.dataset] = ck.data
        print(f"checkpoint: {ck.label}")
    if not names:
        names = [next(iter(preloaded))] if preloaded else ["tiny"]
    catalog = catalog_lib.Catalog(names, preloaded=preloaded)
    main_name = names[0]
    ds = catalog.get(main_name)
    results = None
    if args.results:
        results = load_results(args.results, ds, args.split, args.allow_missing, args.allow_extra)
    if args.source == "results" and results is None:
        raise ValueError("--source results needs --results FILE")
    if args.source == "checkpoint" and not args.checkpoint:
        raise ValueError("--source checkpoint needs --checkpoint DIR")
    source = args.source or ("results" if results else "checkpoint" if args.checkpoint else "tier1")
    default = {"dataset": main_name, "split": results.splits[0] if results else None, "source": source,
               "robot": "1" if args.robot else "0", "mode": "replay" if (results or args.checkpoint) else "walk",
               "size": "sharp" if args.sharp else None}
    if results:
        first = next(iter(results.entries))
        if first in ds.rows[default["split"]]:
            default["episode"] = first
    default = {k: v for k, v in default.items() if v is not None}
    return server_lib.App(catalog, agents, results, default), ds, source


def run(args) -> int:
    app, ds, source = build_app(args)
    if args.export:
        out_dir, iid = args.export
        fileio_check(out_dir)
        try:
            split, row = ds.find(iid)
            paths = export_lib.export_episode(app, ds, split, row, source, args.robot, out_dir)
        except catalog_lib.RequestError as e:
            raise ValueError(f"--export {iid}: {e.message}") from None
        print(f"exported {iid} ({paths['steps']} steps, source {source}{', robot' if args.robot else ''}):")
        for k in ("html", "gif", "mp4"):
            if paths[k]:
                print(f"  {k}: {paths[k]}")
        if paths["note"]:
            print(f"  mp4: not written: {paths['note']}")
        return 0
    if args.screenshot:
        return screenshot(app, args.screenshot, args.screenshot_steps)
    server = server_lib.make_server(app, args.host, args.port, log=print if args.verbose else (lambda s: None),
                                    debug=cli.debug_enabled(sys.argv))
    if not server_lib.is_loopback(args.host):
        print(f"warning: --host {args.host} is not a loopback address: anyone who can reach this machine can use the "
              "viewer (it serves only its page and the data named on the command line)", file=sys.stderr)
    threading.Thread(target=app.warm, args=(ds.name,), daemon=True).start()  # compile while the browser opens
    print(f"vlnjax viewer: {server_lib.url_of(server)}  (Ctrl-C to stop)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("stopped")
    finally:
        server.server_close()
    return 0


def screenshot(app, out: str, steps: int) -> int:
    """Serve on a free port in a thread, open the page's default state in headless Chromium, take ``steps`` replay
    steps (or none in walk mode) and save the window as a PNG."""
    import urllib.parse

    from vlnjax import fileio
    from vlnjax.viewer import browser

    why = browser.missing()
    if why:
        raise ValueError(f"--screenshot: {why}")
    server = server_lib.make_server(app, "127.0.0.1", 0)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    driver = browser.start(1600, 1150)
    try:
        driver.get(server_lib.url_of(server) + "#" + urllib.parse.urlencode(app.default))
        browser.wait_views(driver, 600)
        if app.default.get("mode") == "replay":
            for _ in range(steps):
                driver.execute_script("document.getElementById('step-next').click()")  # clears #fpv's ready
                browser.wait_views(driver, 120)
        err = driver.execute_script("const e = document.getElementById('error'); return e.hidden ? '' : e.textContent")
        if err:
            raise ValueError(f"--screenshot: the page shows an error: {err}")
        fileio.write_bytes(out, driver.get_screenshot_as_png(), "screenshot")
        print(f"wrote {out}")
    finally:
        driver.quit()
        server.shutdown()
        server.server_close()
    return 0


def fileio_check(out_dir: str) -> None:
    from vlnjax import fileio

    fileio.check_output_dir(out_dir, "--export folder")


def main(argv=None) -> int:
    return cli.run_main(lambda a: run(parse_args(a)), argv)


if __name__ == "__main__":
    sys.exit(main())
