"""What v2 can say about a route: segments, landmarks along them, doorways, the start and the goal, each a fact
that is true in the house. ``RoutePlan(scene, nodes, heading, cfg)`` is built once per path; the three
instructions choose among its facts (``realise``).

Every landmark is an object visible (``scene.vis``) from a node of the part of the path it is said about.
Relations (sides are of the walking direction: +1 right, -1 left):

- past: the object's centre projects strictly inside path edge k (0.05 < t < 0.95) within ``PAST_GAP`` metres of
  the edge (surface), on side ``side``; a rug the edge runs over is "crossed" instead;
- between: two "past" objects of one edge on opposite sides;
- towards: the object lies within ``AHEAD_DEG`` of the segment's direction seen from its first node, within
  ``AHEAD_GAP`` metres of its last node;
- turn_at: the object is within ``TURN_GAP`` metres (surface) of the node where the turn is made;
- door_past: a doorway beside an edge (as "past") that the path does not take, with the room beyond it;
- door_taken: the doorway the path takes out of a hallway, with its rank among the doorways on that side counted
  from where the walk down the hallway starts ("the second door on your left");
- start: objects ahead of / behind the start heading, or next to the start;
- goal: next to / near / in front of / on the left or right of / between / just before / just past objects,
  at the end of the hallway, in the middle or a corner of the room, just inside the room, in a doorway.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.language.speaker.config import SpeakerConfig
from vlnjax.env.language.speaker.geometry import Path, Seg, wrap
from vlnjax.env.language.speaker.scene import Scene

PAST_GAP = 1.5  # metres from an edge to an object's surface for "past"
AHEAD_DEG = 20.0
AHEAD_GAP = 2.5
TURN_GAP = 1.8
NEAR_GAP = 2.2  # goal "near"
NEXT_GAP = 1.1  # goal "next to"
DOOR_GAP = 1.6
RUG = C.OBJECT_INDEX["rug"]
HALL = C.ROOM_INDEX["hallway"]
# How much a class stands out as a landmark (big, distinctive furniture first).
SALIENCE = {"piano": 3.0, "bed": 2.5, "sofa": 2.5, "fridge": 2.5, "bathtub": 2.2, "stove": 2.0, "bookshelf": 2.0,
            "tv": 2.0, "table": 2.0, "counter": 1.8, "desk": 1.8, "toilet": 1.8, "sink": 1.6, "cabinet": 1.5,
            "bench": 1.5, "plant": 1.4, "lamp": 1.3, "chair": 1.2, "painting": 1.3, "mirror": 1.2, "rug": 1.0}


@dataclasses.dataclass
class Landmark:
    obj: int  # local object index (scene arrays)
    kind: str  # past / cross / between / towards / turn_at
    edge: int = -1
    node: int = -1
    side: int = 0
    other: int = -1  # the second object of "between"
    score: float = 1.0


@dataclasses.dataclass
class DoorRef:
    door: int  # local door index
    edge: int  # path edge it is beside (door_past) or the path position of the door node (door_taken)
    side: int
    room: int  # the room beyond the doorway
    ordinal: int = 0  # door_taken: rank among the doorways on that side (0 = not countable)
    start: int = -1  # door_taken: path position where the count starts


@dataclasses.dataclass
class Step:
    seg: Seg
    index: int
    landmarks: list[Landmark]
    at_turn: list[Landmark]
    doors_passed: list[DoorRef]
    door_taken: DoorRef | None


@dataclasses.dataclass
class Goal:
    relations: list[tuple[str, tuple[int, ...]]]  # (relation, local objects)
    hall_end: bool = False
    middle: bool = False
    corner: bool = False
    just_inside: bool = False
    door: int = -1  # the goal is this doorway


@dataclasses.dataclass
class Start:
    facing: list[int]
    behind: list[int]
    near: list[int]


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else v * 0.0


def _side(d, rel) -> int:
    """+1 if rel lies to the right of direction d, -1 to the left (R2R headings: clockwise from +y)."""
    c = d[1] * rel[0] - d[0] * rel[1]
    return 1 if c > 0 else -1


class RoutePlan:
    """Facts about one reference path (local object / door indices of ``scene``)."""

    def __init__(self, scene: Scene, nodes: list[int], heading: float, cfg: SpeakerConfig):
        self.scene = sc = scene
        self.path = path = Path(scene, nodes, heading, cfg)
        self.nodes, self.xy, self.heading = nodes, path.xy, heading
        n_e = len(nodes) - 1
        self.seen = sc.vis[nodes]  # [N, O] objects visible from each path node
        self.visible = self.seen.any(0)
        d = np.diff(self.xy, axis=0)
        # raw projection parameter and surface gap of every object to every edge [O, E]
        if len(sc.obj_xy):
            rel = sc.obj_xy[:, None] - self.xy[:-1][None]
            self.t_raw = (rel * d[None]).sum(-1) / np.maximum((d * d).sum(-1), 1e-9)[None]
        else:
            self.t_raw = np.zeros((0, n_e))
        key: dict = {}
        for o in np.nonzero(self.visible)[0]:
            key.setdefault((int(sc.obj_cls[o]), int(sc.obj_col[o])), []).append(int(o))
        self.key_visible = key  # (class, colour) -> objects visible from the path with it
        self.key_count = [len(key.get((int(c), int(k)), ())) for c, k in zip(sc.obj_cls, sc.obj_col)]
        on_path = set(int(sc.vp_door[v]) for v in nodes if sc.vp_door[v] >= 0)
        self.doors_on_path = on_path
        self.steps = [self._step(j, seg, on_path) for j, seg in enumerate(path.segs)]
        self.start = self._start()
        self.goal = self._goal()

    # -- segments ---------------------------------------------------------------------------------

    def _score(self, o: int, gap: float) -> float:
        s = SALIENCE[C.OBJECT_CLASSES[int(self.scene.obj_cls[o])]] / (1.0 + max(gap, 0.0))
        return s * 3.0 if self.key_count[o] == 1 else s

    def key_visible_of(self, o: int) -> list[int]:
        """Objects visible from the path with o's class and colour."""
        return self.key_visible.get((int(self.scene.obj_cls[o]), int(self.scene.obj_col[o])), [])

    def _step(self, j: int, seg: Seg, on_path: set) -> Step:
        sc, path = self.scene, self.path
        lms: list[Landmark] = []
        no = len(sc.obj_xy)
        if no:
            ks = np.arange(seg.s, seg.e)
            t, gap = self.t_raw[:, ks], path.obj_edge_dist[:, ks]
            seen = (self.seen[ks] | self.seen[ks + 1]).T  # [O, k]
            ok = (t > 0.05) & (t < 0.95) & (gap <= PAST_GAP) & seen
            for o in np.nonzero(ok.any(1))[0]:
                i = int(np.argmax(ok[o]))
                k, g = int(ks[i]), float(gap[o, i])
                if sc.obj_cls[o] == RUG and g <= -0.3:
                    lms.append(Landmark(int(o), "cross", edge=k, score=self._score(o, 0.0)))
                elif sc.obj_cls[o] != RUG or g > 0.0:
                    lms.append(Landmark(int(o), "past", edge=k, side=int(path.obj_side[o, k]), score=self._score(o, g)))
        past = [m for m in lms if m.kind == "past"]
        for a in past:
            for b in past:
                if a.obj < b.obj and a.edge == b.edge and a.side != b.side:
                    lms.append(Landmark(a.obj, "between", edge=a.edge, other=b.obj, score=a.score + b.score))
        at_turn = []
        if no:
            p0, p1 = self.xy[seg.s], self.xy[seg.e]
            rel = sc.obj_xy - p0
            dist = np.linalg.norm(rel, axis=1)
            cos = (rel @ _unit(p1 - p0)) / np.maximum(dist, 1e-9)
            gap_end = path.obj_node_dist[:, seg.e]
            ahead = (cos >= math.cos(math.radians(AHEAD_DEG))) & (gap_end <= AHEAD_GAP) & (dist > 1.0)
            ahead &= self.seen[seg.s]
            ahead &= sc.obj_room == path.rooms[seg.e]  # "into the kitchen towards the fridge": in the room walked into
            for o in np.nonzero(ahead)[0]:
                lms.append(Landmark(int(o), "towards", node=seg.e, edge=seg.s, score=self._score(o, float(gap_end[o]))))
            if seg.s > 0:
                g = path.obj_node_dist[:, seg.s]
                near = (g <= TURN_GAP) & self.seen[seg.s] & (sc.obj_cls != RUG)
                at_turn = [Landmark(int(o), "turn_at", node=seg.s, score=self._score(o, float(g[o])))
                           for o in np.nonzero(near)[0]]
        return Step(seg, j, lms, at_turn, self._doors_passed(seg, on_path), self._door_taken(seg))

    def _doors_passed(self, seg: Seg, on_path: set) -> list[DoorRef]:
        sc = self.scene
        out = []
        if not len(sc.door_xy):
            return out
        a, b = self.xy[seg.s: seg.e], self.xy[seg.s + 1: seg.e + 1]  # [k, 2]
        e = b - a
        rel = sc.door_xy[:, None] - a[None]  # [D, k, 2]
        t = (rel * e[None]).sum(-1) / np.maximum((e * e).sum(-1), 1e-9)[None]
        lat = np.linalg.norm(rel - t[..., None] * e[None], axis=-1)
        ok = (t > 0.05) & (t < 0.95) & (lat > 0.3) & (lat <= DOOR_GAP)
        for dd in np.nonzero(ok.any(1))[0]:
            if int(dd) in on_path:
                continue
            i = int(np.argmax(ok[dd]))
            k = seg.s + i
            room_here = self.path.rooms[k]
            if room_here not in sc.door_rooms[dd]:
                continue
            beyond = [int(r) for r in sc.door_rooms[dd] if r != room_here]
            if beyond and sc.rtype(beyond[0]) >= 0:
                out.append(DoorRef(int(dd), k, _side(e[i], sc.door_xy[dd] - a[i]), beyond[0]))
        return out

    def _door_taken(self, seg: Seg) -> DoorRef | None:
        """The doorway at the end of a walk down a hallway, with its rank on its side."""
        sc, path, nodes = self.scene, self.path, self.nodes
        p = seg.e if sc.vp_door[nodes[seg.e]] >= 0 else -1
        if p < 0 and seg.e + 1 < len(nodes) and sc.vp_door[nodes[seg.e + 1]] >= 0:
            p = seg.e + 1
        if p < 0:
            return None
        dd = int(sc.vp_door[nodes[p]])
        hall = [r for r in sc.door_rooms[dd] if sc.rtype(int(r)) == HALL]
        if not hall or sc.rtype(path.rooms[seg.s]) != HALL:
            return None
        q = seg.s
        if p - 1 <= q:
            return None
        dirn = _unit(self.xy[p - 1] - self.xy[q])
        if np.linalg.norm(self.xy[p - 1] - self.xy[q]) < 1.5:
            return None
        beyond = [int(r) for r in sc.door_rooms[dd] if r != hall[0]]
        rel = sc.door_xy[dd] - self.xy[q]
        side = _side(dirn, rel)
        along_d = float(np.dot(rel, dirn))
        count = 0
        for o in range(len(sc.door_xy)):
            if hall[0] not in sc.door_rooms[o]:
                continue
            r = sc.door_xy[o] - self.xy[q]
            along = float(np.dot(r, dirn))
            lat = abs(float(dirn[1] * r[0] - dirn[0] * r[1]))
            if lat < 0.5 or _side(dirn, r) != side:
                continue
            if o != dd and (abs(along - along_d) < 0.6 or abs(along) < 0.6):
                return DoorRef(dd, p, side, beyond[0] if beyond else -1, 0, q)  # too close to count reliably
            if 0.0 < along <= along_d + 1e-6:
                count += 1
        return DoorRef(dd, p, side, beyond[0] if beyond else -1, count if 1 <= count <= 5 else 0, q)

    # -- start and goal ---------------------------------------------------------------------------

    def _start(self) -> Start:
        sc = self.scene
        facing, behind, near = [], [], []
        h = math.degrees(self.heading)
        for o in np.nonzero(self.seen[0])[0]:
            rel = sc.obj_xy[o] - self.xy[0]
            dist = float(np.linalg.norm(rel))
            rel_deg = wrap(math.degrees(math.atan2(rel[0], rel[1])) - h)
            if abs(rel_deg) <= 20.0 and dist <= 5.0:
                facing.append(int(o))
            elif abs(rel_deg) >= 150.0 and dist <= 4.0:
                behind.append(int(o))
            if dist - sc.obj_r[o] <= 1.0 and sc.obj_cls[o] != RUG:
                near.append(int(o))
        return Start(facing, behind, near)

    def _goal(self) -> Goal:
        sc, path = self.scene, self.path
        g = len(self.nodes) - 1
        gp = self.xy[g]
        fdir = _unit(self.xy[g] - self.xy[g - 1])
        rel_all = []
        for o in np.nonzero(self.seen[g])[0]:
            o = int(o)
            rel = sc.obj_xy[o] - gp
            gap = float(np.linalg.norm(rel)) - sc.obj_r[o]
            if gap > 3.5:
                continue
            ang = math.degrees(math.acos(float(np.clip(np.dot(_unit(rel), fdir), -1, 1))))
            if gap <= NEXT_GAP and sc.obj_cls[o] != RUG:
                rel_all.append(("next to", (o,)))
            elif gap <= NEAR_GAP and sc.obj_cls[o] != RUG:
                rel_all.append(("near", (o,)))
            if ang <= 35.0 and gap <= 2.0:
                rel_all.append(("in front of", (o,)))
            elif ang <= 30.0 and 1.0 < gap <= 3.5:
                rel_all.append(("before", (o,)))
            elif 50.0 <= ang <= 130.0 and gap <= 2.0:
                rel_all.append(("right" if _side(fdir, rel) > 0 else "left", (o,)))
            t = self.t_raw[o, g - 1]
            if 0.3 < t < 0.95 and path.obj_edge_dist[o, g - 1] <= PAST_GAP and sc.obj_cls[o] != RUG:
                rel_all.append(("past", (o,)))
            if sc.obj_cls[o] == RUG and gap <= -0.2:
                rel_all.append(("on", (o,)))
        near = [o for r, (o,) in rel_all if r in ("next to", "near")]
        for i, a in enumerate(near):
            for b in near[i + 1:]:
                ab = sc.obj_xy[b] - sc.obj_xy[a]
                t = float(np.dot(gp - sc.obj_xy[a], ab) / max(np.dot(ab, ab), 1e-9))
                lat = np.linalg.norm(gp - (sc.obj_xy[a] + t * ab))
                if 0.2 < t < 0.8 and lat <= 0.8 and np.linalg.norm(ab) <= 4.5:
                    rel_all.append(("between", (a, b)))
        goal = Goal(rel_all)
        groom = int(sc.vp_room[self.nodes[g]])
        room = path.rooms[g]
        if room >= 0:
            b = sc.room_box[room]
            if sc.rtype(room) == HALL:
                long_x = (b[2] - b[0]) >= (b[3] - b[1])
                ax = 0 if long_x else 1
                if abs(fdir[ax]) >= 0.7:
                    end = b[2 + ax] if fdir[ax] > 0 else b[ax]
                    goal.hall_end = abs(end - gp[ax]) <= 2.0
            else:
                c = np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2])
                goal.middle = np.linalg.norm(gp - c) <= min(1.0, 0.2 * min(b[2] - b[0], b[3] - b[1]))
                dx = min(gp[0] - b[0], b[2] - gp[0])
                dy = min(gp[1] - b[1], b[3] - gp[1])
                goal.corner = dx <= 1.3 and dy <= 1.3
            entered = [i for i in range(1, g) if sc.vp_door[self.nodes[i]] >= 0 and path.rooms[i + 1] == room]
            if entered:
                i = entered[-1]
                goal.just_inside = g - i <= 2 and np.linalg.norm(gp - self.xy[i]) <= 2.0 and path.rooms[i - 1] != room
        if sc.vp_door[self.nodes[g]] >= 0:
            goal.door = int(sc.vp_door[self.nodes[g]])
        self.goal_room = groom
        return goal
