"""First-person views and panorama strips from the project's raycaster (``vlnjax.env.perception.render``), as PNG.

CPU budget: a view is rendered at a small resolution (``SIZES["small"]``, 120 x 160, tens of ms on a CPU once
compiled; ``"sharp"`` is 240 x 320) and every image is cached by (dataset, house, quantised pose, mode, size), so
walking back and forth or replaying again costs nothing. Poses are quantised before rendering (heading to 0.5 deg,
position to 1 cm), so the cached image is exactly the image of the quantised pose. One lock per render program
serialises its JAX work (the server is threaded; compiling the same program twice at once would only waste the CPU).

The strip is the 12 level headings 0, 30, ..., 330 deg (absolute, R2R convention: clockwise from +y) side by side,
each tile ``PANO_SIZE`` with the horizontal field of view the aspect ratio gives (about 75 deg, as R2R's 640 x 480).
"""

from __future__ import annotations

import collections
import io
import math
import threading

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.perception import render as render_lib

SIZES = {"small": (120, 160), "sharp": (240, 320)}
PANO_SIZE = (90, 120)
DEPTH_RANGE = 8.0  # metres mapped onto the grey ramp (farther is black)
MODES = ("rgb", "depth")
CACHE_ENTRIES = 2048


def config(size: str) -> render_lib.RenderConfig:
    h, w = SIZES[size] if size in SIZES else PANO_SIZE
    return render_lib.RenderConfig(height=h, width=w)


def hfov_deg(size: str = "small") -> float:
    return config(size).hfov_deg


def quantise(x: float, y: float, heading: float, elevation: float) -> tuple[float, float, float, float]:
    """Position to 1 cm, heading (radians, wrapped to [0, 2 pi)) to 0.5 deg, elevation to 0.5 deg."""
    hd = (round(math.degrees(heading) * 2) / 2) % 360.0
    el = round(math.degrees(elevation) * 2) / 2
    return round(x, 2), round(y, 2), math.radians(hd), math.radians(el)


def depth_image(depth: np.ndarray) -> np.ndarray:
    """[h, w] metres -> [h, w, 3] uint8: near is light, ``DEPTH_RANGE`` and beyond black (a smooth grey ramp)."""
    v = 1.0 - np.clip(depth / DEPTH_RANGE, 0.0, 1.0)
    g = (255 * v ** 1.5).astype(np.uint8)
    return np.repeat(g[..., None], 3, -1)


def png(img: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(img)).save(buf, "PNG", optimize=False)
    return buf.getvalue()


def to_uint8(rgb: np.ndarray) -> np.ndarray:
    return (np.clip(rgb, 0.0, 1.0) * 255 + 0.5).astype(np.uint8)


class Views:
    """Cached renders of the datasets of a ``Catalog`` (``Dataset.scene_dev``: the device floor plans).

    One lock per render program (view size, panorama): a view and a strip render (or compile) side by side, two
    requests for the same program wait for each other; the cache has its own short-held lock."""

    def __init__(self, entries: int = CACHE_ENTRIES):
        self._cache: collections.OrderedDict = collections.OrderedDict()
        self._entries = entries
        self._cache_lock = threading.Lock()
        self._locks = {name: threading.Lock() for name in (*SIZES, "pano")}
        self.hits = self.misses = 0

    def _get(self, key):
        with self._cache_lock:
            if key in self._cache:
                self._cache.move_to_end(key)
                self.hits += 1
                return self._cache[key]
            return None

    def _put(self, key, value):
        with self._cache_lock:
            self.misses += 1
            self._cache[key] = value
            if len(self._cache) > self._entries:
                self._cache.popitem(last=False)
        return value

    def _cached(self, key, make, program: str | None = None):
        out = self._get(key)
        if out is not None:
            return out
        if program is None:
            return self._put(key, make())
        with self._locks[program]:
            out = self._get(key)  # made while this request waited
            return out if out is not None else self._put(key, make())

    def arrays(self, ds, h: int, x: float, y: float, heading: float, elevation: float, size: str = "small"):
        """(rgb uint8 [h, w, 3], depth float32 [h, w]) at a pose; ValueError for a pose outside the house."""
        x, y, heading, elevation = quantise(x, y, heading, elevation)

        def make():
            pose = np.array([x, y, C.CAMERA_HEIGHT, heading, elevation], np.float32)
            v = render_lib.render(ds.scene_dev, h, pose, config(size))
            return to_uint8(v.rgb), np.asarray(v.depth, np.float32)

        return self._cached(("arr", ds.name, h, x, y, heading, elevation, size), make, size)

    def view_png(self, ds, h: int, x: float, y: float, heading: float, elevation: float, mode: str = "rgb",
                 size: str = "small") -> bytes:
        key = ("png", ds.name, h) + quantise(x, y, heading, elevation) + (mode, size)

        def make():
            rgb, depth = self.arrays(ds, h, x, y, heading, elevation, size)
            return png(rgb if mode == "rgb" else depth_image(depth))

        return self._cached(key, make)

    def pano_arrays(self, ds, h: int, x: float, y: float, elevation: float = 0.0):
        """(rgb uint8 [h, 12 w, 3], depth [h, 12 w]) of the 12 headings 0, 30, ..., 330 deg."""
        x, y, _, elevation = quantise(x, y, 0.0, elevation)

        def make():
            hd = np.radians(np.arange(C.NUM_HEADINGS) * C.HEADING_STEP)
            poses = np.stack([np.full(12, x), np.full(12, y), np.full(12, C.CAMERA_HEIGHT), hd,
                              np.full(12, elevation)], -1).astype(np.float32)
            v = render_lib.render(ds.scene_dev, np.zeros(12, np.int32) + h, poses, config("pano"))
            return (np.concatenate(list(to_uint8(v.rgb)), 1), np.concatenate(list(np.asarray(v.depth)), 1))

        return self._cached(("pano", ds.name, h, x, y, elevation), make, "pano")

    def pano_png(self, ds, h: int, x: float, y: float, elevation: float = 0.0, mode: str = "rgb") -> bytes:
        key = ("pano_png", ds.name, h) + quantise(x, y, 0.0, elevation) + (mode,)

        def make():
            rgb, depth = self.pano_arrays(ds, h, x, y, elevation)
            return png(rgb if mode == "rgb" else depth_image(depth))

        return self._cached(key, make)

    def warm(self, ds, h: int = 0, sizes=("small",)) -> None:
        """Compile the render programs (a view of each of ``sizes``, a strip) in parallel threads (server start)."""
        x, y = (float(c) for c in ds.houses.vp_pos[h, 0, :2])
        jobs = [lambda s=s: self.arrays(ds, h, x, y, 0.0, 0.0, s) for s in sizes]
        jobs.append(lambda: self.pano_arrays(ds, h, x, y))
        threads = [threading.Thread(target=j, daemon=True) for j in jobs]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
