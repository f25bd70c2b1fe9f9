"""Export one episode's replay: a self-contained HTML page, an animated GIF and (when ffmpeg is installed) an MP4.

    paths = export_episode(app, ds, split, row, source, robot, out_dir)

- ``<instr_id>_<source>.html``: the viewer's own page (``static/``) with its CSS and JavaScript inlined and the data
  embedded (``window.VLNJAX_BUNDLE``: the house, the episode, the replay, and every step's first-person view (RGB and
  depth, 320 x 240) and panorama strip as PNG data URIs), so it opens from disk with no server and no network;
- ``<instr_id>_<source>.gif``: per step, the top-down map (``vlnjax.report.maps.top_down_map``: the reference path,
  the agent's path so far, the robot's driven track and collisions) beside the first-person view, with the step,
  the decision and NE in the title;
- ``<instr_id>_<source>.mp4``: the same frames through ``ffmpeg`` (H.264), only when ``ffmpeg`` is on the PATH (the
  returned dict says ``mp4: None`` and why otherwise).

Every file is written through ``vlnjax.fileio`` (atomic).
"""

from __future__ import annotations

import base64
import io
import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from vlnjax import fileio
from vlnjax.viewer import scene
from vlnjax.viewer import views as views_lib

SCRIPTS = ("viewer-map.js", "viewer.js")  # the page's scripts, inlined in this order
FRAME_MS = 900  # per step in the GIF / MP4 (the last frame is held three times as long)


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode()


def _script_json(obj) -> str:
    """JSON safe inside a <script> element (no "</" that could close it)."""
    return json.dumps(obj, separators=(",", ":")).replace("</", "<\\/")


def bundle(app, ds, split: str, row: int, replay: dict) -> dict:
    """Everything the page needs offline for one replay."""
    h = int(ds.data.split(split).episodes.house[row])
    images = {}
    for i, st in enumerate(replay["steps"]):
        x, y, hd, el = st["pose"]
        for mode in views_lib.MODES:
            images[f"view:{mode}:{i}"] = _data_uri(app.views.view_png(ds, h, x, y, hd, el, mode, "sharp"))
        images[f"pano:rgb:{i}"] = _data_uri(app.views.pano_png(ds, h, x, y, el, "rgb"))
    info = app.r_info({})
    info["default"] = {"dataset": ds.name, "split": split}
    return {"info": info, "house": scene.house_json(ds.data, h),
            "episode": scene.episode_json(ds.data, split, row, ds.texts[split][row]), "replay": replay,
            "images": images}


def html_page(static: dict, data: dict, title: str) -> str:
    page = static["index.html"].decode()
    page = page.replace("<title>vlnjax viewer</title>", f"<title>{_escape(title)}</title>")
    page = page.replace('<link rel="stylesheet" href="viewer.css">',
                        f"<style>\n{static['viewer.css'].decode()}\n</style>")
    for name in SCRIPTS:
        js = static[name].decode().replace("</script", "<\\/script")
        page = page.replace(f'<script src="{name}"></script>', f"<script>\n{js}\n</script>")
    bundle_js = f"<script>window.VLNJAX_BUNDLE = {_script_json(data)};</script>\n"
    i = page.index("<script>")
    return page[:i] + bundle_js + page[i:]


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def frames(app, ds, split: str, row: int, replay: dict, dpi: int = 90) -> list[bytes]:
    """PNG frames: the map with the paths so far | the first-person view (matplotlib, Agg)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from vlnjax.report import maps as maps_lib

    sp = ds.data.split(split)
    h = int(sp.episodes.house[row])
    house = ds.data.houses.index(h) if hasattr(ds.data.houses, "index") else ds.data.houses
    ref = np.asarray(sp.episodes.path[row])[: int(sp.episodes.path_len[row])]
    iid = sp.instr_ids[row]
    robot = replay["env"] == "robot"
    out = []
    steps = replay["steps"]
    for i, st in enumerate(steps):
        fig = Figure(figsize=(12.8, 5.6), dpi=dpi, facecolor="white")
        FigureCanvasAgg(fig)
        ax_map, ax_fpv = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.15, 1.0]})
        nodes = [s["node"] for s in steps[: i + 1]]
        tracks = None
        if robot:
            xy = np.array([s["pose"][:2] for s in steps[: i + 1]])
            hit = np.array([s["collided"] for s in steps[: i + 1]])
            tracks = [(xy, "tab:blue", "robot (driven)", hit)]
        maps_lib.top_down_map(house, path=[(ref, "tab:green", "reference"), (nodes, "tab:red", "agent")],
                              ax=ax_map, tracks=tracks)  # (lays the figure out: tight_layout)
        fig.subplots_adjust(top=0.84, bottom=0.17)  # room for the two-line title and the legend
        x, y, hd, el = st["pose"]
        rgb, _ = app.views.arrays(ds, h, x, y, hd, el, "sharp")
        ax_fpv.imshow(rgb, interpolation="bilinear")
        ax_fpv.set_xticks([])
        ax_fpv.set_yticks([])
        ax_fpv.set_title(f"{st['id']} ({st['room'] or 'unknown room'}), heading {np.degrees(hd) % 360:.0f} deg",
                         fontsize=10)
        dec = st.get("decision")
        m = st.get("metrics") or {}
        what = dec["action_name"] if dec else "end of episode"
        ne = f"NE {m['NE']:.2f} m" if "NE" in m else ""
        fig.suptitle(f"{iid} · {replay['label']}\nstep {i} / {len(steps) - 1}: {what}  ·  {ne}"
                     + (f"  ·  {replay['collisions']} collision(s)" if robot and replay.get("collisions") is not None
                        else ""), fontsize=10)
        canvas = fig.canvas
        canvas.draw()
        out.append(views_lib.png(np.asarray(canvas.buffer_rgba())[..., :3]))
    return out


def gif_bytes(pngs: list[bytes]) -> bytes:
    from PIL import Image

    imgs = [Image.open(io.BytesIO(p)).convert("RGB") for p in pngs]
    pal = [im.convert("P", palette=Image.Palette.ADAPTIVE, colors=255) for im in imgs]
    durations = [FRAME_MS] * (len(pal) - 1) + [3 * FRAME_MS]
    buf = io.BytesIO()
    pal[0].save(buf, format="GIF", save_all=True, append_images=pal[1:], duration=durations, loop=0, optimize=False)
    return buf.getvalue()


def mp4_bytes(pngs: list[bytes]) -> tuple[bytes | None, str]:
    """(MP4 bytes, '') through ffmpeg, or (None, why not)."""
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        return None, "ffmpeg is not installed (apt-get install ffmpeg); wrote the HTML and the GIF only"
    with tempfile.TemporaryDirectory(prefix="vlnjax-export-") as tmp:
        for i, p in enumerate(pngs + [pngs[-1]] * 2):  # hold the last frame
            fileio.write_bytes(Path(tmp) / f"f{i:04d}.png", p, "video frame")
        out = Path(tmp) / "out.mp4"
        cmd = [ffmpeg, "-loglevel", "error", "-y", "-framerate", f"{1000 / FRAME_MS:.4f}", "-i",
               str(Path(tmp) / "f%04d.png"), "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264",
               "-pix_fmt", "yuv420p", "-r", "25", str(out)]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if r.returncode != 0 or not out.exists():
            return None, f"ffmpeg failed ({r.returncode}): {r.stderr.strip()[:300]}"
        return out.read_bytes(), ""


def export_episode(app, ds, split: str, row: int, source: str, robot: bool, out_dir) -> dict:
    """Write the HTML, the GIF and (with ffmpeg) the MP4 of one episode; returns {kind: path or None, 'note'}."""
    out_dir = fileio.make_dirs(out_dir, "export folder")
    replay = app.replay(ds, split, row, source, robot)
    iid = ds.data.split(split).instr_ids[row]
    stem = f"{iid}_{source}{'_robot' if replay['env'] == 'robot' else ''}"
    title = f"vlnjax replay {iid} · {replay['label']}"
    page = html_page(app.static, bundle(app, ds, split, row, replay), title)
    paths = {"html": fileio.write_text(out_dir / f"{stem}.html", page, "exported replay page")}
    pngs = frames(app, ds, split, row, replay)
    paths["gif"] = fileio.write_bytes(out_dir / f"{stem}.gif", gif_bytes(pngs), "exported replay GIF")
    mp4, why = mp4_bytes(pngs)
    paths["mp4"] = fileio.write_bytes(out_dir / f"{stem}.mp4", mp4, "exported replay MP4") if mp4 else None
    paths["note"] = why
    paths["steps"] = len(replay["steps"])
    return paths
