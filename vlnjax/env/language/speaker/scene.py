"""What v2 knows about one house: which objects each viewpoint sees, and the words each object and room keeps.

``Scene(houses, h)`` extends ``geometry.House`` with

- ``vis [V, O]`` bool: object o is visible from viewpoint v. A straight 2-D sight line from the camera to at least
  two of five points on the object's outline facing the camera crosses no wall face and passes no other object
  taller than a rug (``house.line_of_sight``'s rule: the same ``segments_intersect`` / ``segment_point_distance``),
  the object is within ``SEE_RANGE`` metres, subtends at least ``MIN_ANGLE_DEG``, and some part of its height
  range falls inside the panorama's elevation range (+-60 deg: a rug right under the camera is not in view);
- per object (local index): ``size`` ("small" / "large" / "": radius against the class's nominal radius,
  grounded), and the ungrounded, per-object-consistent words ``kind``, ``material``, ``style``, ``detail``,
  ``subject`` (a painting's), ``shade`` (a shade of its colour), ``opinion`` ("beautiful"), drawn from a hash of
  its class, colour and position, so that every instruction mentioning the object says the same;
- per object, grounded: ``place`` ("corner" / "wall" / "middle" of its room) and ``neighbour`` (a nearby object
  of another class, for "the lamp next to the sofa") and ``above`` (a painting / mirror / tv hung above it);
- per room: ``room_kind`` (a name the instance keeps: "laundry room", "garden", "master bedroom" for the
  largest bedroom), ``room_size`` (by area, grounded), ``room_floor`` / ``room_feature`` (consistent),
  ``room_classes`` (object classes it holds); with appearance v2 houses (``Houses.room_wall_colour`` >= 0) the
  rendered ``wall_colour`` / ``wall_pattern`` / ``floor_material`` names (grounded), and then no ungrounded word
  about walls or floors; per door: ``door_kind`` ("sliding", consistent).
"""

from __future__ import annotations

import math
import random
import zlib

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.language.speaker import lexicon as L
from vlnjax.env.language.speaker import objects as O
from vlnjax.env.language.speaker.geometry import House
from vlnjax.env.world.house import OBJECT_SHAPE, segment_point_distance, segments_intersect

SEE_RANGE = 6.5  # metres from the camera to the object's centre
MIN_ANGLE_DEG = 2.5  # the object's angular width
MAX_ELEV_DEG = 58.0  # the panorama's views reach +-60 deg
SAMPLE_DEG = (-60.0, -30.0, 0.0, 30.0, 60.0)  # outline points, around the direction to the camera
MIN_SAMPLES = 2
SMALL, LARGE = 0.93, 1.07  # radius / nominal radius thresholds of the size words
NEIGHBOUR_GAP = 0.6  # "the lamp next to the sofa": surfaces at most this far apart


def _weighted(rng: random.Random, options):
    names = [n for n, _ in options]
    return rng.choices(names, weights=[w for _, w in options])[0]


def visibility(cam_xy: np.ndarray, obj_xy, obj_r, obj_z, walls, cam_z: float = C.CAMERA_HEIGHT) -> np.ndarray:
    """[V, O] bool: object o visible from camera v (see the module docstring)."""
    nv, no = len(cam_xy), len(obj_xy)
    out = np.zeros((nv, no), bool)
    if nv == 0 or no == 0:
        return out
    rel = obj_xy[None] - cam_xy[:, None]  # [V, O, 2] camera -> object
    dist = np.linalg.norm(rel, axis=-1)
    wide = np.degrees(2 * np.arctan2(obj_r[None], np.maximum(dist, 1e-6))) >= MIN_ANGLE_DEG
    vi, oi = np.nonzero(wide & (dist <= SEE_RANGE))  # only pairs in range are traced: [P]
    if not len(vi):
        return out
    back = np.arctan2(-rel[vi, oi, 1], -rel[vi, oi, 0])  # direction object -> camera
    ang = back[:, None] + np.radians(SAMPLE_DEG)[None]  # [P, S]
    flat = obj_z[oi, 1] < 0.3  # rugs: points inside the outline (nothing of a rug stands up to hide it)
    rad = np.where(flat, 0.6 * obj_r[oi], obj_r[oi] * 1.002)[:, None, None]
    pts = obj_xy[oi][:, None] + rad * np.stack([np.cos(ang), np.sin(ang)], -1)  # [P, S, 2]
    a = np.broadcast_to(cam_xy[vi][:, None], pts.shape)
    clear = np.ones(pts.shape[:-1], bool)
    if len(walls):
        hit = segments_intersect(a[..., None, :], pts[..., None, :], walls[None, None, :, :2], walls[None, None, :, 2:])
        clear &= ~hit.any(-1)
    bi = np.nonzero(obj_z[:, 1] > 0.3)[0]
    if len(bi):
        d = segment_point_distance(a[..., None, :], pts[..., None, :], obj_xy[bi][None, None])  # [P, S, B]
        hidden = (d < obj_r[bi][None, None]) & (bi[None, None, :] != oi[:, None, None])  # not by itself
        clear &= ~hidden.any(-1)
    hd = np.linalg.norm(pts - a, axis=-1)  # horizontal distance to each point
    zc = np.clip(cam_z, obj_z[oi, 0], obj_z[oi, 1])[:, None]
    in_view = np.abs(zc - cam_z) <= math.tan(math.radians(MAX_ELEV_DEG)) * hd
    out[vi, oi] = (clear & in_view).sum(-1) >= MIN_SAMPLES
    return out


class Scene(House):
    """``geometry.House`` plus visibility and the words each object and room keeps (NumPy, unpadded)."""

    def __init__(self, houses, h: int):
        super().__init__(houses, h)
        om = np.asarray(houses.obj_mask[h])
        self.obj_z = np.asarray(houses.obj_z[h])[om].astype(np.float64)
        wm = np.asarray(houses.wall_mask[h])
        walls = np.asarray(houses.wall_seg[h])[wm].astype(np.float64)
        vm = np.asarray(houses.vp_mask[h])
        self.vis = np.zeros((len(self.xy), len(self.obj_xy)), bool)
        self.vis[vm] = visibility(self.xy[vm], self.obj_xy, self.obj_r, self.obj_z, walls)
        self._object_words()
        self._placement()
        self._looks(houses, h)
        self._room_words()

    def _object_words(self):
        n = len(self.obj_cls)
        self.size = [""] * n
        self.kind, self.material, self.style, self.detail = [""] * n, [""] * n, [""] * n, [""] * n
        self.subject, self.shade, self.opinion = [""] * n, [""] * n, [""] * n
        for o in range(n):
            cls = C.OBJECT_CLASSES[int(self.obj_cls[o])]
            col = C.COLOURS[int(self.obj_col[o])]
            x, y = self.obj_xy[o]
            rng = random.Random(zlib.crc32(f"{cls}/{col}/{x:.2f}/{y:.2f}".encode()))
            ratio = self.obj_r[o] / OBJECT_SHAPE[cls][0]
            self.size[o] = "small" if ratio <= SMALL else "large" if ratio >= LARGE else ""
            room = self.rtype(int(self.obj_room[o])) if int(self.obj_room[o]) >= 0 else -1
            rname = C.ROOM_TYPES[room] if room >= 0 else "*"
            kinds = O.KINDS[cls].get(rname, O.KINDS[cls]["*"])
            self.kind[o] = _weighted(rng, kinds)
            mats = O.MATERIALS.get(cls, ())
            if mats and rng.random() < 0.6:
                self.material[o] = rng.choices(mats, weights=[1.0 / (i + 1) ** 0.6 for i in range(len(mats))])[0]
            if cls in O.STYLE_CLASSES and rng.random() < 0.35:
                self.style[o] = O.STYLES[rng.randrange(len(O.STYLES))]
            details = O.DETAILS.get(cls, ())
            if details and rng.random() < 0.45:
                self.detail[o] = details[rng.randrange(len(details))]
            if cls == "painting" and rng.random() < 0.75:
                self.subject[o] = O.SUBJECTS[rng.randrange(len(O.SUBJECTS))]
            if rng.random() < 0.3:
                self.opinion[o] = L.ADJ_NICE[rng.randrange(len(L.ADJ_NICE))]
            shades = L.COLOUR_NAMES[col][1:]
            self.shade[o] = shades[min(int(rng.paretovariate(1.0)) - 1, len(shades) - 1)]

    def _placement(self):
        """Where each object stands in its room (grounded): "corner", "wall" (against / on it), "middle" or "";
        and its nearest other object within ``NEIGHBOUR_GAP`` metres (surface to surface), -1 if none."""
        n = len(self.obj_cls)
        self.place = [""] * n
        self.neighbour = [-1] * n
        for o in range(n):
            r = int(self.obj_room[o])
            if not (0 <= r < len(self.room_box)) or not np.isfinite(self.room_box[r, 0]):
                continue
            b, (x, y), rad = self.room_box[r], self.obj_xy[o], self.obj_r[o]
            gx = min(x - b[0], b[2] - x) - rad
            gy = min(y - b[1], b[3] - y) - rad
            if gx <= 0.5 and gy <= 0.5:
                self.place[o] = "corner"
            elif min(gx, gy) <= 0.12:
                self.place[o] = "wall"
            elif np.hypot(x - (b[0] + b[2]) / 2, y - (b[1] + b[3]) / 2) <= 0.15 * min(b[2] - b[0], b[3] - b[1]):
                self.place[o] = "middle"
        self.above = [-1] * n  # a wall object hung above another object ("the painting above the sofa")
        wall_cls = [C.OBJECT_INDEX[c] for c in ("painting", "mirror", "tv")]
        for o in range(n):
            if int(self.obj_cls[o]) not in wall_cls:
                continue
            for p in range(n):
                if p == o or int(self.obj_cls[p]) in wall_cls or self.obj_cls[p] == C.OBJECT_INDEX["rug"]:
                    continue
                gap = np.linalg.norm(self.obj_xy[o] - self.obj_xy[p]) - self.obj_r[o] - self.obj_r[p]
                if gap <= 0.35 and self.obj_z[p, 1] < self.obj_z[o, 0] and self.obj_room[p] == self.obj_room[o]:
                    self.above[o] = p
                    break
        if n > 1:
            gap = np.linalg.norm(self.obj_xy[:, None] - self.obj_xy[None], axis=-1)
            gap -= self.obj_r[:, None] + self.obj_r[None]
            gap[np.arange(n), np.arange(n)] = np.inf
            gap[self.obj_cls[:, None] == self.obj_cls[None]] = np.inf  # "the chair next to the chair" says nothing
            best = gap.argmin(1)
            for o in range(n):
                if gap[o, best[o]] <= NEIGHBOUR_GAP and self.obj_room[o] == self.obj_room[best[o]]:
                    self.neighbour[o] = int(best[o])

    def _looks(self, houses, h: int):
        """The rendered wall colour / pattern and floor material names of appearance v2 rooms ('' in v1)."""
        nr = len(self.room_type)
        self.wall_colour, self.wall_pattern, self.floor_material = [""] * nr, [""] * nr, [""] * nr
        wall = getattr(houses, "room_wall_colour", None)
        self.looks = wall is not None and bool((np.asarray(wall[h])[self.room_type >= 0] >= 0).any())
        if not self.looks:
            return
        wall, pat = np.asarray(houses.room_wall_colour[h]), np.asarray(houses.room_wall_pattern[h])
        floor = np.asarray(houses.room_floor_material[h])
        for r in range(nr):
            if self.room_type[r] >= 0 and wall[r] >= 0:
                self.wall_colour[r] = C.WALL_COLOURS[int(wall[r])].replace("-", " ")
                self.wall_pattern[r] = C.WALL_PATTERNS[int(pat[r])]
                self.floor_material[r] = C.FLOOR_MATERIALS[int(floor[r])]

    def _room_words(self):
        nr = len(self.room_type)
        self.room_kind, self.room_size, self.room_floor = [""] * nr, [""] * nr, [""] * nr
        self.room_feature = [""] * nr
        box = self.room_box
        area = np.where(np.isfinite(box[:, 0]), (box[:, 2] - box[:, 0]) * (box[:, 3] - box[:, 1]), 0.0)
        self.room_area = area
        bedrooms = [r for r in range(nr) if self.room_type[r] == C.ROOM_INDEX["bedroom"]]
        master = max(bedrooms, key=lambda r: area[r]) if len(bedrooms) >= 2 else -1
        self.room_classes = [set() for _ in range(nr)]
        for o in range(len(self.obj_cls)):
            r = int(self.obj_room[o])
            if 0 <= r < nr:
                self.room_classes[r].add(int(self.obj_cls[o]))
        typical = {}
        for r in range(nr):
            t = int(self.room_type[r])
            if t >= 0:
                typical.setdefault(t, []).append(area[r])
        for r in range(nr):
            t = int(self.room_type[r])
            if t < 0:
                continue
            name = C.ROOM_TYPES[t]
            b = box[r]
            rng = random.Random(zlib.crc32(f"{name}/{b[0]:.2f}/{b[1]:.2f}/{b[2]:.2f}/{b[3]:.2f}".encode()))
            if r == master:
                self.room_kind[r] = L.MASTER_BEDROOM[min(int(rng.paretovariate(1.3)) - 1, 3)]
            elif name in L.ROOM_KINDS:
                self.room_kind[r] = _weighted(rng, L.ROOM_KINDS[name])
            if name not in ("hallway", "outdoors"):
                self.room_size[r] = "small" if area[r] < 17.0 else "large" if area[r] > 28.0 else ""
            floors = L.FLOORING.get(name, ())
            if floors and rng.random() < 0.5:
                self.room_floor[r] = floors[rng.randrange(len(floors))]
            if name != "outdoors" and rng.random() < 0.4:
                self.room_feature[r] = L.ROOM_FEATURES[rng.randrange(len(L.ROOM_FEATURES))]
            if self.looks:  # the rendered walls and floor are described as they are; no invented ones
                if self.room_floor[r] in L.FLOOR_ONLY:
                    self.room_floor[r] = ""
                if self.room_feature[r] not in L.ROOM_FEATURES_CEILING:
                    self.room_feature[r] = ""
        self.door_kind = []
        for d in range(len(self.door_xy)):
            x, y = self.door_xy[d]
            rng = random.Random(zlib.crc32(f"door/{x:.2f}/{y:.2f}".encode()))
            self.door_kind.append(_weighted(rng, L.DOOR_KINDS))
