"""Plain NumPy reference raycaster (no JAX): the ground truth ``render.py`` is tested and benchmarked against.

A direct 3-D formulation, independent of the 2.5-D xi-cell scheme: for every pixel the world-space ray
``d = f + x r + y u`` (f, r, u the camera's forward, right and up unit vectors, so the ray parameter is
the z-depth) is intersected with every wall as a vertical rectangle (its segment times [0, ceiling]),
every cylinder (side, top and bottom discs; cylinders containing the camera are skipped), the floor and
the ceiling, and the nearest hit wins. Same conventions, palette and outputs as ``render.render_view``.
"""

from __future__ import annotations

import math

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.perception import render as R


def _house_np(house):
    return {k: np.asarray(getattr(house, k)) for k in R.Scene._fields}


def _wall_pattern(pattern: int, p) -> float:
    """Brightness factor of a wall pattern at hit point p (appearance v2): stripes along the wall, panel below."""
    if pattern == 1 and int(math.floor((p[0] + p[1]) / C.STRIPE_PERIOD)) % 2 == 1:
        return C.WALL_PATTERN_SHADE[1]
    if pattern == 2 and p[2] < C.PANEL_HEIGHT:
        return C.WALL_PATTERN_SHADE[2]
    return 1.0


def _floor_pattern(pattern: int, p) -> float:
    """The same for floors: planks across x, a checkerboard of tiles."""
    if pattern == 1 and int(math.floor(p[0] / C.PLANK_WIDTH)) % 2 == 1:
        return C.FLOOR_PATTERN_SHADE[1]
    if pattern == 2 and int(math.floor(p[0] / C.TILE_SIZE) + math.floor(p[1] / C.TILE_SIZE)) % 2 == 1:
        return C.FLOOR_PATTERN_SHADE[2]
    return 1.0


def render_reference(house, pose, cfg: R.RenderConfig = R.RenderConfig()) -> R.View:
    """One view of one house (unbatched leaves) at ``pose = (x, y, z, heading, elevation)``; NumPy leaves."""
    s = _house_np(house)
    cx, cy, cz, th, el = (float(v) for v in np.asarray(pose, np.float64))
    h = np.array([math.sin(th), math.cos(th), 0.0])
    r = np.array([math.cos(th), -math.sin(th), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    fwd = math.cos(el) * h + math.sin(el) * z
    up = -math.sin(el) * h + math.cos(el) * z
    xs, ys = R.pixel_grid(cfg)
    cam = np.array([cx, cy, cz])

    wm = s["wall_mask"]
    p0 = s["wall_seg"][wm, :2].astype(np.float64)
    e = (s["wall_seg"][wm, 2:] - s["wall_seg"][wm, :2]).astype(np.float64)
    wall_ids = np.nonzero(wm)[0]
    col_rgb = np.array(C.COLOUR_RGB)
    objs = [o for o in np.nonzero(s["obj_mask"])[0]]
    ceil = C.CEILING_HEIGHT

    def room_at(px, py):
        for k in range(len(s["room_mask"])):
            if not s["room_mask"][k]:
                continue
            x0, y0, x1, y1 = s["room_box"][k]
            if x0 <= px <= x1 and y0 <= py <= y1:
                return k
        return -1

    hh, ww = cfg.height, cfg.width
    rgb = np.zeros((hh, ww, 3), np.float32)
    depth = np.zeros((hh, ww), np.float32)
    kind = np.zeros((hh, ww), np.int32)
    room = np.full((hh, ww), -1, np.int32)
    obj = np.full((hh, ww), -1, np.int32)
    for j in range(hh):
        for i in range(ww):
            d = fwd + xs[i] * r + ys[j] * up
            wall_lam, wall_k = math.inf, -1
            if len(p0):  # walls: vertical rectangles over their segments
                den = d[0] * e[:, 1] - d[1] * e[:, 0]
                qx, qy = p0[:, 0] - cx, p0[:, 1] - cy
                with np.errstate(divide="ignore", invalid="ignore"):
                    lam = (qx * e[:, 1] - qy * e[:, 0]) / den
                    u = (qx * d[1] - qy * d[0]) / den
                zz = cz + lam * d[2]
                ok = (np.abs(den) > 1e-12) & (lam > 0) & (u >= 0) & (u <= 1) & (zz >= 0) & (zz <= ceil)
                if ok.any():
                    k = int(np.argmin(np.where(ok, lam, np.inf)))
                    wall_lam, wall_k = float(lam[k]), int(wall_ids[k])
            obj_lam, obj_k, obj_tag = math.inf, -1, ""
            for o in objs:  # objects: closed cylinders
                ox, oy = (float(v) for v in s["obj_pos"][o])
                rad = float(s["obj_radius"][o])
                z0, z1 = (float(v) for v in s["obj_z"][o])
                if not z1 > z0:
                    continue
                if (cx - ox) ** 2 + (cy - oy) ** 2 <= rad * rad and z0 <= cz <= z1:
                    continue  # camera inside: invisible
                a = d[0] ** 2 + d[1] ** 2
                b = (cx - ox) * d[0] + (cy - oy) * d[1]
                c = (cx - ox) ** 2 + (cy - oy) ** 2 - rad * rad
                disc = b * b - a * c
                if a > 0 and disc >= 0:
                    lam = (-b - math.sqrt(disc)) / a
                    if lam > 0 and z0 <= cz + lam * d[2] <= z1 and lam < obj_lam:
                        obj_lam, obj_k, obj_tag = lam, int(o), "side"
                if d[2] != 0:
                    for zc in (z0, z1):
                        lam = (zc - cz) / d[2]
                        if 0 < lam < obj_lam:
                            px, py = cx + lam * d[0], cy + lam * d[1]
                            if (px - ox) ** 2 + (py - oy) ** 2 <= rad * rad:
                                obj_lam, obj_k, obj_tag = lam, int(o), "cap"
            plane = math.inf  # floor / ceiling
            if d[2] < 0:
                plane = -cz / d[2]
            elif d[2] > 0:
                plane = (ceil - cz) / d[2]
            what, best = None, math.inf
            if obj_lam < min(wall_lam, plane):
                what, best = (obj_tag, obj_k), obj_lam
            elif wall_lam <= plane and math.isfinite(wall_lam):
                what, best = ("wall", wall_k), wall_lam
            elif math.isfinite(plane):
                p = cam + plane * d
                k = room_at(p[0], p[1])
                if d[2] < 0:
                    what, best = ("floor", k), plane
                elif k >= 0 and s["room_type"][k] != R.OUTDOORS:
                    what, best = ("ceiling", k), plane
            if what is None:
                kind[j, i] = R.SKY
                depth[j, i] = cfg.far
                rgb[j, i] = R.SKY_RGB
                continue
            depth[j, i] = min(best, cfg.far)
            tag, k = what
            hit = cam + best * d
            if tag == "wall":
                kind[j, i] = R.WALL
                wr = int(s["wall_room"][k])
                t = int(s["room_type"][wr])
                ev = s["wall_seg"][k, 2:] - s["wall_seg"][k, :2]
                shade = R.WALL_SHADE_X + (1 - R.WALL_SHADE_X) * abs(ev[0]) / max(math.hypot(*ev), 1e-12)
                rgb[j, i] = s["room_wall_rgb"][wr] * shade * _wall_pattern(int(s["room_wall_pattern"][wr]), hit)
                room[j, i] = t
            elif tag in ("side", "cap"):
                kind[j, i] = R.OBJECT
                obj[j, i] = k
                rgb[j, i] = col_rgb[s["obj_colour"][k]] * (1.0 if tag == "side" else R.CAP_SHADE)
            else:
                kind[j, i] = R.FLOOR if tag == "floor" else R.CEILING
                shade = R.FLOOR_SHADE if tag == "floor" else R.CEILING_SHADE
                if k >= 0:
                    t = int(s["room_type"][k])
                    room[j, i] = t
                    if tag == "floor":
                        rgb[j, i] = s["room_floor_rgb"][k] * shade * _floor_pattern(int(s["room_floor_pattern"][k]), hit)
                    else:
                        rgb[j, i] = s["room_ceiling_rgb"][k] * shade
                else:
                    rgb[j, i] = np.array(R.VOID_RGB) * shade
    return R.View(rgb=rgb, depth=depth, kind=kind, room=room, obj=obj)
