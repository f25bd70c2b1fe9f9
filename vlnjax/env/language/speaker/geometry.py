"""Path geometry shared by both speakers: per-house lookup tables (``House``), the room of every path node
(door viewpoints take whichever of their two rooms gives the fewest room changes), segments cut at room changes
and turns (``Seg``), object-to-edge distances and sides (``Path``).

Door viewpoints carry the label of one of their two rooms (``vp_room``); shortest paths often
chain door viewpoints along a hallway. For describing a path each door viewpoint is assigned the
one of its two rooms that gives the fewest room changes (a small dynamic programme), so a walk
along the hallway past three doorways reads "walk down the hallway", not "enter the bedroom, exit
the bedroom, enter the office".
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np

from vlnjax.env.language.speaker.config import SpeakerConfig

class House:
    """Per-house lookup tables (NumPy, unpadded)."""

    def __init__(self, houses, h: int):
        vm = np.asarray(houses.vp_mask[h])
        self.xy = np.asarray(houses.vp_pos[h])[:, :2].astype(np.float64)
        self.vp_room = np.asarray(houses.vp_room[h]).astype(np.int64)
        rm = np.asarray(houses.room_mask[h])
        self.room_box = np.where(rm[:, None], np.asarray(houses.room_box[h]), np.nan).astype(np.float64)
        self.room_type = np.where(rm, np.asarray(houses.room_type[h]), -1).astype(np.int64)
        valid = vm & (self.vp_room >= 0) & (self.vp_room < len(rm))
        valid[valid] &= rm[self.vp_room[valid]]
        self.vp_room = np.where(valid, self.vp_room, -1)
        dm = np.asarray(houses.door_mask[h])
        dpos = np.asarray(houses.door_pos[h])[dm].astype(np.float64)
        self.door_rooms = np.asarray(houses.door_rooms[h])[dm].astype(np.int64)
        self.door_xy = dpos
        self.vp_door = np.full(len(self.xy), -1, np.int64)
        if len(dpos):
            d = np.linalg.norm(self.xy[:, None] - dpos[None], axis=-1)
            near = d.min(1) < 0.05
            self.vp_door[near & vm] = d.argmin(1)[near & vm]
        om = np.asarray(houses.obj_mask[h])
        self.obj_idx = np.nonzero(om)[0]
        self.obj_xy = np.asarray(houses.obj_pos[h])[om].astype(np.float64)
        self.obj_r = np.asarray(houses.obj_radius[h])[om].astype(np.float64)
        self.obj_cls = np.asarray(houses.obj_class[h])[om].astype(np.int64)
        self.obj_col = np.asarray(houses.obj_colour[h])[om].astype(np.int64)
        self.obj_room = np.asarray(houses.obj_room[h])[om].astype(np.int64)
        key = Counter(zip(self.obj_cls.tolist(), self.obj_col.tolist()))
        cls = Counter(self.obj_cls.tolist())
        self.key_count = np.array([key[(a, b)] for a, b in zip(self.obj_cls.tolist(), self.obj_col.tolist())], np.int64)
        self.cls_count = np.array([cls[a] for a in self.obj_cls.tolist()], np.int64)

    def rtype(self, room: int) -> int:
        return int(self.room_type[room]) if room >= 0 else -1

    def rooms_at(self, p: np.ndarray, eps: float = 1e-4) -> set[int]:
        """Rooms whose rectangle contains point p (both rooms on a shared boundary)."""
        b = self.room_box
        inside = (b[:, 0] - eps <= p[0]) & (p[0] <= b[:, 2] + eps) & (b[:, 1] - eps <= p[1]) & (p[1] <= b[:, 3] + eps)
        return set(np.nonzero(inside)[0].tolist())


def wrap(deg):
    return (deg + 180.0) % 360.0 - 180.0


def effective_rooms(hs: House, nodes: list[int]) -> list[int]:
    """Room per path node; door viewpoints take whichever of their two rooms minimises room changes.

    An edge whose midpoint lies in neither room of its two ends (e.g. between two doorways of the
    same kitchen) costs 2, so the kitchen such an edge crosses is not silently skipped.
    """
    mids = [hs.rooms_at(0.5 * (hs.xy[a] + hs.xy[b])) for a, b in zip(nodes[:-1], nodes[1:])]
    cands = []
    for v in nodes:
        d = hs.vp_door[v]
        own = int(hs.vp_room[v])
        if d >= 0:
            pair = [int(r) for r in hs.door_rooms[d] if r >= 0]
            opts = [own] + [r for r in pair if r != own]
            cands.append([(r, 0.0 if r == own else 0.01) for r in opts])
        else:
            cands.append([(own, 0.0)])
    # Viterbi over candidates: cost = changes + small penalty for leaving a door's own label.
    cost = [c for _, c in cands[0]]
    back = []
    for i in range(1, len(nodes)):
        new, bp = [], []
        for r, pen in cands[i]:
            best, arg = math.inf, 0
            for j, (rp, _) in enumerate(cands[i - 1]):
                c = cost[j] + (0.0 if rp == r else 1.0)
                if mids[i - 1] and rp not in mids[i - 1] and r not in mids[i - 1]:
                    c += 2.0
                if c < best:
                    best, arg = c, j
            new.append(best + pen)
            bp.append(arg)
        cost = new
        back.append(bp)
    k = int(np.argmin(cost))
    out = [cands[-1][k][0]]
    for i in range(len(nodes) - 1, 0, -1):
        k = back[i - 1][k]
        out.append(cands[i - 1][k][0])
    return out[::-1]


@dataclasses.dataclass
class Seg:
    s: int  # first path position
    e: int  # last path position
    turn: float  # degrees at s: >0 right, <0 left (relative to heading on arrival / start heading)
    room_a: int  # effective room of s..e-1
    room_b: int  # effective room of e
    length: float
    via: int | None = None  # a room passed straight through between room_a and room_b

    @property
    def crossing(self) -> bool:
        return self.room_a != self.room_b or self.via is not None


class Path:
    """Geometry of one reference path: segments, objects near each part of it."""

    def __init__(self, hs: House, nodes: list[int], heading: float, cfg: SpeakerConfig):
        self.hs = hs
        self.nodes = nodes
        xy = hs.xy[nodes]
        self.xy = xy
        d = np.diff(xy, axis=0)
        self.edge_len = np.hypot(d[:, 0], d[:, 1])
        self.edge_dir = np.degrees(np.arctan2(d[:, 0], d[:, 1]))
        n_e = len(d)
        turns = [wrap(self.edge_dir[0] - math.degrees(heading))]
        turns += [wrap(self.edge_dir[i] - self.edge_dir[i - 1]) for i in range(1, n_e)]
        self.turns = turns
        self.rooms = effective_rooms(hs, nodes)
        self.goal_door = int(hs.vp_door[nodes[-1]])
        # segments
        segs = []
        s = 0
        for i in range(1, n_e):
            if abs(turns[i]) >= cfg.turn_deg or self.rooms[i] != self.rooms[i - 1]:
                segs.append(self._seg(s, i))
                s = i
        segs.append(self._seg(s, n_e))
        # "enter the bathroom. exit the bathroom into the office" -> "go through the bathroom into the office"
        merged = [segs[0]]
        for seg in segs[1:]:
            prev = merged[-1]
            if prev.crossing and prev.via is None and seg.crossing and seg.via is None and abs(seg.turn) < 25.0:
                merged[-1] = Seg(prev.s, seg.e, prev.turn, prev.room_a, seg.room_b, prev.length + seg.length, via=prev.room_b)
            else:
                merged.append(seg)
        self.segs = merged
        # object-to-edge distances [O, E] (surface distance), along-edge parameter and side
        if len(hs.obj_xy):
            p1 = xy[:-1][None]  # [1, E, 2]
            dd = d[None]
            rel = hs.obj_xy[:, None, :] - p1  # [O, E, 2]
            t = np.clip((rel * dd).sum(-1) / np.maximum((dd * dd).sum(-1), 1e-9), 0.0, 1.0)
            proj = p1 + t[..., None] * dd
            self.obj_edge_dist = np.linalg.norm(hs.obj_xy[:, None, :] - proj, axis=-1) - hs.obj_r[:, None]
            cross = dd[..., 1] * rel[..., 0] - dd[..., 0] * rel[..., 1]  # >0: object on the right
            self.obj_side = np.sign(cross)
            self.obj_t = t
            self.obj_node_dist = np.linalg.norm(hs.obj_xy[:, None, :] - xy[None], axis=-1) - hs.obj_r[:, None]
        else:
            self.obj_edge_dist = np.zeros((0, n_e))
            self.obj_side = np.zeros((0, n_e))
            self.obj_t = np.zeros((0, n_e))
            self.obj_node_dist = np.zeros((0, n_e + 1))

    def _seg(self, s, e):
        return Seg(s, e, self.turns[s], self.rooms[s], self.rooms[e], float(self.edge_len[s:e].sum()))

    def seg_candidates(self, seg: Seg, radius: float) -> list[tuple[int, int, str]]:
        """(local object index, nearest edge, where) for objects along ``seg``; where in {past, towards}."""
        out = []
        if not len(self.hs.obj_xy):
            return out
        rooms = set(self.rooms[seg.s: seg.e + 1])
        sub = self.obj_edge_dist[:, seg.s: seg.e]
        for o in np.nonzero(sub.min(1) <= radius)[0]:
            if int(self.hs.obj_room[o]) not in rooms:
                continue
            k = seg.s + int(sub[o].argmin())
            ahead = k == seg.e - 1 and self.obj_t[o, k] >= 0.999 and self.obj_node_dist[o, seg.e] <= radius
            out.append((int(o), k, "towards" if ahead else "past"))
        return out

    def node_candidates(self, pos: int, radius: float, rooms: set) -> list[int]:
        if not len(self.hs.obj_xy):
            return []
        ok = (self.obj_node_dist[:, pos] <= radius) & np.isin(self.hs.obj_room, list(rooms))
        return [int(o) for o in np.nonzero(ok)[0]]



def path_nodes(episodes, i: int) -> list[int]:
    """Episode i's reference path as a list of viewpoint indices (at least two)."""
    n = int(episodes.path_len[i])
    nodes = [int(x) for x in np.asarray(episodes.path[i])[:n]]
    if len(nodes) < 2:
        raise ValueError(f"episode {i}: the reference path has {len(nodes)} node(s); the speaker needs at least 2")
    return nodes


def distinct(one, n: int) -> list:
    """``n`` instructions ``one(k)`` for k = 0, 1, ... with distinct texts (a repeat is redrawn, up to 20 n draws)."""
    out, seen, k = [], set(), 0
    while len(out) < n:
        info = one(k)
        k += 1
        if info.text in seen and k < 20 * n:
            continue
        seen.add(info.text)
        out.append(info)
    return out
