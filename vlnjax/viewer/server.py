"""The viewer's HTTP server: the standard library's ``ThreadingHTTPServer`` and a fixed table of routes.

Why the standard library: the viewer is a local, single-user tool that serves one page, three static files and a
dozen small JSON / PNG endpoints; ``http.server`` does that with no new dependency (CI installs nothing more), no
event loop to reconcile with JAX's threads, and nothing hidden between the request and the route table (an ASGI
stack would add a framework, a server and their updates for features this does not use). Threads let an image load
while a rollout compiles; JAX work is serialised by locks in ``views`` / ``agents``.

Safe by default:
- binds 127.0.0.1 unless told otherwise; when bound to a loopback address, a request whose ``Host`` is not a
  loopback name is refused (a web page elsewhere cannot reach the server through DNS rebinding);
- only GET / HEAD; the path must be one of ``ROUTES`` or ``STATIC`` exactly; no request path reaches the file
  system (the static files are read once at start from the package, by fixed names);
- every parameter is validated (``catalog``): unknown parameters, unknown ids and out-of-range indices are a 4xx
  with a JSON ``{"error": ...}``; an unexpected exception is a 500 with a one-line JSON error, never a traceback;
- the page's Content-Security-Policy allows only this origin (no network access from the page).
"""

from __future__ import annotations

import http.server
import ipaddress
import json
import math
import sys
import threading
import traceback
import urllib.parse
from importlib import resources
from typing import Callable, Optional

from vlnjax.env import constants as C
from vlnjax.viewer import replay as replay_lib
from vlnjax.viewer import scene
from vlnjax.viewer import views as views_lib
from vlnjax.viewer.catalog import Catalog, RequestError, parse_choice, parse_float

STATIC = {"/": ("index.html", "text/html; charset=utf-8"), "/viewer.js": ("viewer.js", "text/javascript; charset=utf-8"),
          "/viewer-map.js": ("viewer-map.js", "text/javascript; charset=utf-8"),
          "/viewer.css": ("viewer.css", "text/css; charset=utf-8")}
CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; connect-src 'self'; "
       "base-uri 'none'; form-action 'none'; frame-ancestors 'none'")
MAX_REPLAYS = 256  # replays kept (each a few kB of JSON): replaying one again is instant
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "[::1]", "::1")


def static_files() -> dict[str, bytes]:
    """The page's files, read once from the package (``vlnjax/viewer/static``)."""
    root = resources.files("vlnjax.viewer") / "static"
    return {name: (root / name).read_bytes() for name, _ in STATIC.values()}


class Results:
    """A results file offered for replay: ``{instr_id: [(viewpoint_id, heading, elevation)]}`` of one dataset,
    validated at start by ``r2r.score_results`` (the same checks and messages as ``experiments.r2r_eval``)."""

    def __init__(self, path: str, dataset: str, entries: dict, splits: list[str]):
        self.path, self.dataset, self.entries, self.splits = path, dataset, entries, splits

    def describe(self) -> dict:
        return {"key": "results", "label": f"results file {self.path}", "dataset": self.dataset, "robot": False,
                "robot_only": False, "outputs": [], "notes": "", "count": len(self.entries), "splits": self.splits}


class App:
    """Everything the routes read: the catalog, the view cache, the replay sources."""

    def __init__(self, catalog: Catalog, agents: dict, results: Optional[Results] = None,
                 default: Optional[dict] = None, views: Optional[views_lib.Views] = None):
        self.catalog = catalog
        self.agents = dict(agents)
        self.results = results
        self.default = dict(default or {})
        self.views = views or views_lib.Views()
        self.static = static_files()
        self._replays: dict = {}
        self._replay_lock = threading.Lock()

    def warm(self, name: str) -> None:
        """Compile what the first page load needs (the small view, the strip, the metrics) for dataset ``name``;
        run it in a thread at start so the first request does not wait for the compiler."""
        ds = self.catalog.get(name)
        t = threading.Thread(target=replay_lib.prefix_metrics, args=(ds, next(iter(ds.data.splits)), 0, [0]),
                             daemon=True)
        t.start()
        self.views.warm(ds)
        t.join()

    # -- sources ---------------------------------------------------------------------------------

    def sources(self) -> list[dict]:
        out = [self.results.describe()] if self.results else []
        return out + [a.describe() for a in self.agents.values()]

    def replay(self, ds, split: str, row: int, source: str, robot: bool) -> dict:
        key = (ds.name, split, row, source, robot)
        with self._replay_lock:
            if key in self._replays:
                return self._replays[key]
        iid = ds.data.split(split).instr_ids[row]
        text = ds.texts[split][row]
        if source == "results":
            if self.results is None:
                raise RequestError(409, "no results file was given to this server (--results FILE)")
            if ds.name != self.results.dataset:
                raise RequestError(409, f"the results file {self.results.path} is for dataset "
                                        f"{self.results.dataset!r}, not {ds.name!r}")
            if iid not in self.results.entries:
                raise RequestError(404, f"the results file {self.results.path} has no trajectory for episode {iid!r}")
            if robot:
                raise RequestError(409, "a results file is a trajectory on the graph; it does not run on the robot")
            out = replay_lib.from_results(ds, split, row, self.results.entries[iid], f"results file {self.results.path}")
        else:
            agent = self.agents.get(source)
            if agent is None:
                raise RequestError(404, f"unknown replay source {source[:40]!r}; this server offers "
                                        f"{', '.join(s['key'] for s in self.sources()) or 'none'}")
            words = len(scene.instruction_words(ds.data.vocab, text))
            out = agent.replay(ds, split, row, text, words, robot)
        with self._replay_lock:
            self._replays[key] = out
            while len(self._replays) > MAX_REPLAYS:
                self._replays.pop(next(iter(self._replays)))
        return out

    # -- routes ----------------------------------------------------------------------------------

    def r_info(self, q):
        return {"datasets": [{"name": n, "loaded": self.catalog.loaded(n)} for n in self.catalog.names],
                "default": self.default, "sources": self.sources(),
                "hfov_deg": {s: round(views_lib.hfov_deg(s), 3) for s in views_lib.SIZES},
                "pano_hfov_deg": round(views_lib.config("pano").hfov_deg, 3),
                "sizes": {s: list(v) for s, v in views_lib.SIZES.items()}, "pano_size": list(views_lib.PANO_SIZE),
                "success_radius": C.SUCCESS_RADIUS, "room_types": list(C.ROOM_TYPES)}

    def r_dataset(self, q):
        ds = self.catalog.get(q.get("dataset"))
        hs = ds.houses
        splits = []
        for s, sp in ds.data.splits.items():
            splits.append({"name": s, "episodes": sp.size,
                           "houses": sorted({int(h) for h in sp.episodes.house})})
        houses = [{"index": h, "scan": ds.data.scans.scans[h], "viewpoints": scene.num_viewpoints(hs, h)}
                  for h in range(hs.vp_mask.shape[0])]
        return {"name": ds.name, "source": ds.data.source, "splits": splits, "houses": houses}

    def r_episodes(self, q):
        ds = self.catalog.get(q.get("dataset"))
        split = ds.split(q.get("split"))
        sp = ds.data.split(split)
        have = self.results.entries if self.results and self.results.dataset == ds.name else {}
        return {"split": split, "episodes": [
            {"instr_id": iid, "house": int(sp.episodes.house[i]), "text": ds.texts[split][i][:90],
             "results": iid in have} for i, iid in enumerate(sp.instr_ids)]}

    def r_house(self, q):
        ds = self.catalog.get(q.get("dataset"))
        return scene.house_json(ds.data, ds.house(q.get("house")))

    def r_episode(self, q):
        ds = self.catalog.get(q.get("dataset"))
        split = ds.split(q.get("split"))
        row = ds.row(split, q.get("episode"))
        return scene.episode_json(ds.data, split, row, ds.texts[split][row])

    def r_walk(self, q):
        ds = self.catalog.get(q.get("dataset"))
        split = ds.split(q.get("split"))
        row = ds.row(split, q.get("episode"))
        h = int(ds.data.split(split).episodes.house[row])
        return replay_lib.walk_json(ds, split, row, ds.path(h, q.get("path")))

    def r_replay(self, q):
        ds = self.catalog.get(q.get("dataset"))
        split = ds.split(q.get("split"))
        row = ds.row(split, q.get("episode"))
        source = q.get("source") or ""
        robot = parse_choice("robot", q.get("robot"), ("0", "1"), "0") == "1"
        return self.replay(ds, split, row, source, robot)

    def _pose(self, q):
        """(dataset, house, x, y, elevation) of a view request: at a viewpoint (``node``) or a free position
        (``x``, ``y``: the robot's driven path; checked to lie inside the house by the renderer)."""
        ds = self.catalog.get(q.get("dataset"))
        if not ds.data.houses.room_mask.any():
            raise RequestError(409, f"dataset {ds.name!r} has no floor plans to render (real R2R graphs)")
        h = ds.house(q.get("house"))
        lim = math.degrees(views_lib.config("sharp").max_elevation)
        el = math.radians(parse_float("elevation", q.get("elevation"), -lim, lim, 0.0))
        if q.get("node") is not None:
            if q.get("x") is not None or q.get("y") is not None:
                raise RequestError(400, "give either node or x and y, not both")
            v = ds.node(h, q.get("node"))
            x, y = (float(c) for c in ds.houses.vp_pos[h, v, :2])
        else:
            x = parse_float("x", q.get("x"), -1e4, 1e4)
            y = parse_float("y", q.get("y"), -1e4, 1e4)
        return ds, h, x, y, el

    def r_view(self, q):
        ds, h, x, y, el = self._pose(q)
        hd = math.radians(parse_float("heading", q.get("heading"), -7200.0, 7200.0, 0.0))
        mode = parse_choice("mode", q.get("mode"), views_lib.MODES, "rgb")
        size = parse_choice("size", q.get("size"), tuple(views_lib.SIZES), "small")
        try:
            return self.views.view_png(ds, h, x, y, hd, el, mode, size)
        except ValueError as e:
            raise RequestError(400, str(e)) from None

    def r_pano(self, q):
        ds, h, x, y, el = self._pose(q)
        mode = parse_choice("mode", q.get("mode"), views_lib.MODES, "rgb")
        try:
            return self.views.pano_png(ds, h, x, y, el, mode)
        except ValueError as e:
            raise RequestError(400, str(e)) from None


# route -> (handler name, allowed parameters, content type of a successful answer)
ROUTES: dict[str, tuple[str, tuple[str, ...], str]] = {
    "/api/info": ("r_info", (), "json"),
    "/api/dataset": ("r_dataset", ("dataset",), "json"),
    "/api/episodes": ("r_episodes", ("dataset", "split"), "json"),
    "/api/house": ("r_house", ("dataset", "house"), "json"),
    "/api/episode": ("r_episode", ("dataset", "split", "episode"), "json"),
    "/api/walk": ("r_walk", ("dataset", "split", "episode", "path"), "json"),
    "/api/replay": ("r_replay", ("dataset", "split", "episode", "source", "robot"), "json"),
    "/api/view": ("r_view", ("dataset", "house", "node", "x", "y", "heading", "elevation", "mode", "size"), "png"),
    "/api/pano": ("r_pano", ("dataset", "house", "node", "x", "y", "elevation", "mode"), "png"),
}


def parse_query(query: str, allowed) -> dict:
    """``a=1&b=2`` -> {a: "1", b: "2"}; unknown or repeated parameters are a 400."""
    try:
        pairs = urllib.parse.parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query), max_num_fields=32)
    except ValueError as e:
        raise RequestError(400, f"malformed query string: {e}") from None
    out: dict = {}
    for k, v in pairs:
        if k not in allowed:
            raise RequestError(400, f"unknown parameter {k[:40]!r}" + (f"; allowed: {', '.join(allowed)}" if allowed
                                                                        else "; this route takes none"))
        if k in out:
            raise RequestError(400, f"parameter {k!r} given twice")
        out[k] = v
    return out


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return host == "localhost"


def make_handler(app: App, log: Callable[[str], None] = lambda s: None, debug: bool = False):
    class Handler(http.server.BaseHTTPRequestHandler):
        server_version = "vlnjax-viewer"
        sys_version = ""
        protocol_version = "HTTP/1.1"

        def log_message(self, fmt, *args):  # one line per request to ``log`` (quiet by default)
            log(f"{self.address_string()} {fmt % args}")

        def _send(self, status: int, body: bytes, ctype: str, head_only: bool = False):
            self.send_response(status)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store" if ctype.startswith("application/json") else "max-age=3600")
            self.send_header("X-Content-Type-Options", "nosniff")
            self.send_header("Referrer-Policy", "no-referrer")
            if ctype.startswith("text/html"):
                self.send_header("Content-Security-Policy", CSP)
            self.end_headers()
            if not head_only:
                self.wfile.write(body)

        def _error(self, status: int, message: str, head_only: bool = False):
            body = json.dumps({"error": message, "status": status}).encode()
            self._send(status, body, "application/json; charset=utf-8", head_only)

        def _host_ok(self) -> bool:
            bound = self.server.server_address[0]
            if not is_loopback(bound):
                return True
            host = (self.headers.get("Host") or "").strip()
            name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
            return name.lower() in LOOPBACK_NAMES or is_loopback(name)

        def do_HEAD(self):
            self._handle(head_only=True)

        def do_GET(self):
            self._handle()

        def _refuse(self):
            self._error(405, f"method {self.command} not allowed (GET only)")

        do_POST = do_PUT = do_DELETE = do_PATCH = do_OPTIONS = _refuse

        def _handle(self, head_only: bool = False):
            try:
                if not self._host_ok():
                    return self._error(403, "this server answers only requests addressed to localhost",
                                       head_only)
                parts = urllib.parse.urlsplit(self.path)
                path = parts.path
                if path in STATIC:
                    if parts.query:
                        raise RequestError(400, "static files take no parameters")
                    name, ctype = STATIC[path]
                    return self._send(200, app.static[name], ctype, head_only)
                if path not in ROUTES:
                    raise RequestError(404, f"no such page or API route: {path[:80]!r}")
                name, allowed, kind = ROUTES[path]
                out = getattr(app, name)(parse_query(parts.query, allowed))
                if kind == "png":
                    return self._send(200, out, "image/png", head_only)
                body = json.dumps(out, allow_nan=False, separators=(",", ":")).encode()
                return self._send(200, body, "application/json; charset=utf-8", head_only)
            except RequestError as e:
                return self._error(e.status, e.message, head_only)
            except (BrokenPipeError, ConnectionResetError):
                return None
            except Exception as e:  # noqa: BLE001 - the request boundary: a JSON error, never a traceback
                if debug:
                    traceback.print_exc()
                print(f"vlnjax viewer: internal error on {self.path[:200]!r}: {type(e).__name__}: {e}",
                      file=sys.stderr)
                return self._error(500, f"internal error ({type(e).__name__}: {str(e)[:300]}); see the server's "
                                        "output (--debug prints the traceback)", head_only)

    return Handler


class Server(http.server.ThreadingHTTPServer):
    """One thread per request (daemon threads: Ctrl-C ends the server at once)."""

    daemon_threads = True


def make_server(app: App, host: str = "127.0.0.1", port: int = 0, log=lambda s: None, debug: bool = False) -> Server:
    """A server bound to (host, port) (port 0: a free one; ``server.server_address[1]`` says which)."""
    return Server((host, port), make_handler(app, log, debug))


def url_of(server: Server) -> str:
    host, port = server.server_address[:2]
    shown = f"[{host}]" if ":" in host else host
    return f"http://{shown}:{port}/"
