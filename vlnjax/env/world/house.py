"""Procedural R2R-like houses (host-side NumPy generation, deterministic for a seed).

A house is a hallway spine with rooms on both sides, a lobby at the entrance and, sometimes, a
garden (outdoors) beyond it. Rooms are typed with plausible adjacency (living room, dining room
and kitchen in a row near the lobby and connected to each other; bedrooms, bathrooms and offices
off the hallway). Objects are coloured vertical cylinders chosen per room type. Viewpoints sit on a
jittered grid in each room plus one in every doorway; an edge joins two viewpoints within
``max_edge`` metres with a clear line of sight (no wall, no object taller than a rug in between),
as Matterport3D's "unobstructed" flag does, keeping the edges that low-level FORWARD can take. The result is padded and stacked by ``pad_houses``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.world import appearance as app_lib
from vlnjax.env.world import graph
from vlnjax.env.world.types import Houses

WALL_HALF = 0.05  # half wall thickness: each room's faces are inset by this much
DOOR_WIDTH = 1.0

# nominal (radius, z0, z1) per object class
OBJECT_SHAPE = {
    "chair": (0.28, 0.0, 0.9),
    "table": (0.55, 0.0, 0.75),
    "sofa": (0.75, 0.0, 0.85),
    "bed": (0.85, 0.0, 0.6),
    "sink": (0.28, 0.0, 0.9),
    "toilet": (0.25, 0.0, 0.8),
    "bathtub": (0.65, 0.0, 0.6),
    "fridge": (0.4, 0.0, 1.8),
    "stove": (0.35, 0.0, 0.9),
    "counter": (0.55, 0.0, 0.9),
    "tv": (0.45, 0.7, 1.4),
    "lamp": (0.2, 0.0, 1.6),
    "plant": (0.3, 0.0, 1.2),
    "desk": (0.55, 0.0, 0.75),
    "bookshelf": (0.45, 0.0, 2.0),
    "painting": (0.4, 1.2, 1.9),
    "piano": (0.65, 0.0, 1.2),
    "rug": (1.0, 0.0, 0.02),
    "cabinet": (0.4, 0.0, 1.0),
    "mirror": (0.35, 1.0, 1.9),
    "bench": (0.5, 0.0, 0.5),
}
WALL_OBJECTS = ("painting", "mirror", "tv")  # hung on or stood against a wall

ROOM_OBJECTS = {
    "bathroom": ("sink", "toilet", "bathtub", "mirror", "cabinet", "plant"),
    "bedroom": ("bed", "lamp", "cabinet", "desk", "chair", "painting", "rug", "mirror"),
    "dining room": ("table", "chair", "painting", "plant", "cabinet", "lamp"),
    "hallway": ("painting", "plant", "bench", "lamp", "rug", "cabinet"),
    "kitchen": ("fridge", "stove", "counter", "sink", "table", "chair"),
    "living room": ("sofa", "tv", "table", "lamp", "plant", "rug", "piano", "bookshelf", "painting", "chair"),
    "lobby": ("bench", "plant", "painting", "rug", "lamp", "mirror"),
    "office": ("desk", "chair", "bookshelf", "lamp", "plant", "painting"),
    "outdoors": ("plant", "bench", "table", "chair"),
    "stairs": ("painting", "plant", "lamp"),
    "other room": ("cabinet", "bookshelf", "chair", "table", "plant", "piano", "painting"),
}
# The first object listed for a room type is its signature object and always present (appearance v1; v2 uses
# ``appearance.FURNITURE_V2``).


@dataclasses.dataclass(frozen=True)
class HouseConfig:
    """Knobs of the generator. Defaults are tuned so graph statistics land near real R2R."""

    min_side_rooms: int = 2  # rooms per side of the hallway
    max_side_rooms: int = 4
    room_width: tuple[float, float] = (3.5, 6.0)
    room_depth: tuple[float, float] = (4.0, 6.0)
    hall_width: tuple[float, float] = (1.8, 2.6)
    lobby_width: tuple[float, float] = (3.0, 4.5)
    p_outdoors: float = 0.5
    p_dining: float = 0.7
    p_stairs: float = 0.35
    p_side_door: float = 0.3  # door between two neighbouring rooms on the same side
    vp_spacing: float = 3.0  # metres between grid viewpoints inside a room
    vp_jitter: float = 0.3
    vp_margin: float = 0.6  # keep viewpoints this far from walls
    max_vp_per_room: int = 8
    max_vp_hallway: int = 14
    max_edge: float = 3.5  # line-of-sight edges no longer than this (metres)
    lowlevel_hfov: float = 75.0  # keep only edges low-level FORWARD can take at this field of view
    objects_per_10m2: float = 1.6
    max_tries: int = 50  # regenerate (next sub-seed) until the graph is connected


@dataclasses.dataclass
class RawHouse:
    """One unpadded house (NumPy)."""

    room_box: np.ndarray  # [R, 4]
    room_type: np.ndarray  # [R]
    wall_seg: np.ndarray  # [W, 4]
    wall_room: np.ndarray  # [W]
    door_pos: np.ndarray  # [D, 2]
    door_rooms: np.ndarray  # [D, 2]
    obj_pos: np.ndarray  # [O, 2]
    obj_radius: np.ndarray  # [O]
    obj_z: np.ndarray  # [O, 2]
    obj_class: np.ndarray  # [O]
    obj_colour: np.ndarray  # [O]
    obj_room: np.ndarray  # [O]
    vp_pos: np.ndarray  # [V, 3]
    vp_room: np.ndarray  # [V]
    edges: np.ndarray  # [E, 2]
    edge_len: np.ndarray  # [E]
    appearance: dict | None = None  # appearance.APPEARANCE_FIELDS -> [R, ...]; None: v1 (colour by category)


# ----------------------------------------------------------------------------- floor plan


def _room_types_for_sides(rng: np.random.Generator, n_top: int, n_bot: int, cfg: HouseConfig):
    """Assign categories to the side slots (ordered from the lobby end)."""
    public = ["living room"]
    if rng.random() < cfg.p_dining:
        public.append("dining room")
    public.append("kitchen")
    top = public[:n_top]
    remaining_public = public[n_top:]
    private_pool = ["bedroom", "bathroom", "bedroom", "office", "bathroom", "other room", "bedroom"]
    bot = ["bedroom", "bathroom"]
    if rng.random() < cfg.p_stairs:
        bot.append("stairs")
    while len(top) < n_top:
        top.append(private_pool[rng.integers(len(private_pool))])
    extra = list(remaining_public)
    while len(bot) + len(extra) < n_bot:
        bot.append(private_pool[rng.integers(len(private_pool))])
    bot = extra + list(rng.permutation(bot))
    return top, bot[:n_bot]


def _floor_plan(rng: np.random.Generator, cfg: HouseConfig):
    """Rooms [(box, type)] and doors [(centre, (room_a, room_b), axis)] of a spine layout."""
    n_top = int(rng.integers(cfg.min_side_rooms, cfg.max_side_rooms + 1))
    n_bot = int(rng.integers(cfg.min_side_rooms, cfg.max_side_rooms + 1))
    top_types, bot_types = _room_types_for_sides(rng, n_top, n_bot, cfg)
    hw = rng.uniform(*cfg.hall_width)
    wt = rng.uniform(*cfg.room_width, size=n_top)
    wb = rng.uniform(*cfg.room_width, size=n_bot)
    length = max(wt.sum(), wb.sum())
    wt *= length / wt.sum()  # both sides span the whole hallway
    wb *= length / wb.sum()
    rooms: list[tuple[np.ndarray, str]] = []
    doors: list[tuple[np.ndarray, tuple[int, int]]] = []
    rooms.append((np.array([0.0, 0.0, length, hw]), "hallway"))
    hall = 0

    def side(widths, types, top):
        xs = np.concatenate([[0.0], np.cumsum(widths)])
        idx = []
        for i, t in enumerate(types):
            d = rng.uniform(*cfg.room_depth)
            box = np.array([xs[i], hw, xs[i + 1], hw + d]) if top else np.array([xs[i], -d, xs[i + 1], 0.0])
            rooms.append((box, t))
            r = len(rooms) - 1
            idx.append(r)
            lo, hi = box[0] + 0.8, box[2] - 0.8
            dx = rng.uniform(lo, hi) if hi > lo else 0.5 * (box[0] + box[2])
            doors.append((np.array([dx, hw if top else 0.0]), (r, hall)))
        for a, b in zip(idx[:-1], idx[1:]):
            ta, tb = rooms[a][1], rooms[b][1]
            pair = {ta, tb}
            linked = pair in ({"living room", "dining room"}, {"dining room", "kitchen"}, {"living room", "kitchen"})
            if linked or rng.random() < cfg.p_side_door:
                x = rooms[a][0][2]
                y0 = max(rooms[a][0][1], rooms[b][0][1])
                y1 = min(rooms[a][0][3], rooms[b][0][3])
                if top:
                    y0 = max(y0, hw)
                else:
                    y1 = min(y1, 0.0)
                if y1 - y0 > 2.0:
                    doors.append((np.array([x, rng.uniform(y0 + 0.8, y1 - 0.8)]), (a, b)))
        return idx

    side(wt, top_types, True)
    side(wb, bot_types, False)
    # Lobby at the x=0 end of the hallway, one wide opening into it, the entrance on its far side.
    lw = rng.uniform(*cfg.lobby_width)
    lobby_box = np.array([-lw, -1.2, 0.0, hw + 1.2])
    rooms.append((lobby_box, "lobby"))
    lobby = len(rooms) - 1
    doors.append((np.array([0.0, hw / 2]), (lobby, hall)))
    if rng.random() < cfg.p_outdoors:
        ow = rng.uniform(4.0, 6.0)
        rooms.append((np.array([-lw - ow, -2.5, -lw, hw + 2.5]), "outdoors"))
        doors.append((np.array([-lw, hw / 2 + rng.uniform(-0.5, 0.5)]), (len(rooms) - 1, lobby)))
    return rooms, doors, hw


def _walls(rooms, doors, door_width: float):
    """Inset wall faces of every room with gaps at its doors. Returns segs [W, 4], owner [W]."""
    segs, owner = [], []
    half = door_width / 2
    for r, (box, _) in enumerate(rooms):
        x0, y0, x1, y1 = box[0] + WALL_HALF, box[1] + WALL_HALF, box[2] - WALL_HALF, box[3] - WALL_HALF
        sides = [  # (fixed coord axis, fixed value, raw boundary value, span lo, span hi)
            ("y", y0, box[1], x0, x1),
            ("y", y1, box[3], x0, x1),
            ("x", x0, box[0], y0, y1),
            ("x", x1, box[2], y0, y1),
        ]
        for axis, val, raw, lo, hi in sides:
            gaps = []
            for centre, pair in doors:
                if r not in pair:
                    continue
                fixed = centre[1] if axis == "y" else centre[0]
                along = centre[0] if axis == "y" else centre[1]
                if abs(fixed - raw) < 1e-6 and lo < along < hi:
                    gaps.append((along - half, along + half))
            cuts = [lo]
            for g0, g1 in sorted(gaps):
                cuts += [max(g0, lo), min(g1, hi)]
            cuts.append(hi)
            for a, b in zip(cuts[0::2], cuts[1::2]):
                if b - a > 1e-3:
                    segs.append([a, val, b, val] if axis == "y" else [val, a, val, b])
                    owner.append(r)
    return np.array(segs, np.float32), np.array(owner, np.int32)


# ----------------------------------------------------------------------------- geometry


def segments_intersect(p1, p2, q1, q2):
    """Broadcasting test whether segments p1p2 and q1q2 intersect (touching counts). [..., 2] inputs."""

    def orient(a, b, c):
        return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    return ((d1 * d2) <= 0) & ((d3 * d4) <= 0) & ~((d1 == 0) & (d2 == 0) & (d3 == 0) & (d4 == 0))


def segment_point_distance(p1, p2, c):
    """Distance from points c to segments p1p2, broadcasting. [..., 2] inputs."""
    d = p2 - p1
    t = np.clip(((c - p1) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-12), 0.0, 1.0)
    proj = p1 + t[..., None] * d
    return np.linalg.norm(c - proj, axis=-1)


def line_of_sight(a: np.ndarray, b: np.ndarray, walls: np.ndarray, obj_pos, obj_radius, obj_top) -> np.ndarray:
    """[Na, Nb] bool: straight segment a_i-b_j crosses no wall and no blocking object."""
    p1 = a[:, None, None, :]
    p2 = b[None, :, None, :]
    q1 = walls[None, None, :, :2]
    q2 = walls[None, None, :, 2:]
    clear = ~segments_intersect(p1, p2, q1, q2).any(-1)
    blocking = obj_top > 0.3  # rugs do not block
    if blocking.any():
        c = obj_pos[blocking][None, None, :, :]
        r = obj_radius[blocking][None, None, :]
        d = segment_point_distance(a[:, None, None, :], b[None, :, None, :], c)
        clear &= ~(d < r).any(-1)
    return clear


# ----------------------------------------------------------------------------- contents


def _viewpoints(rng, rooms, doors, cfg: HouseConfig):
    pos, room = [], []
    for r, (box, t) in enumerate(rooms):
        w, d = box[2] - box[0], box[3] - box[1]
        m = cfg.vp_margin
        cap = cfg.max_vp_hallway if t == "hallway" else cfg.max_vp_per_room
        uw, ud = max(w - 2 * m, 0.0), max(d - 2 * m, 0.0)
        # ceil so the actual spacing never exceeds vp_spacing (edges stay under max_edge)
        nx = int(np.ceil(uw / cfg.vp_spacing)) + 1
        ny = int(np.ceil(ud / cfg.vp_spacing)) + 1
        while nx * ny > cap:
            if nx >= ny:
                nx -= 1
            else:
                ny -= 1
        if nx * ny < 2:
            nx, ny = (2, 1) if w >= d else (1, 2)
        ex = min(uw, (nx - 1) * cfg.vp_spacing)  # capped rooms leave wider margins instead
        ey = min(ud, (ny - 1) * cfg.vp_spacing)
        cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
        xs = np.linspace(cx - ex / 2, cx + ex / 2, nx)
        ys = np.linspace(cy - ey / 2, cy + ey / 2, ny)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        pts = np.stack([gx.ravel(), gy.ravel()], -1)
        pts = pts + rng.uniform(-cfg.vp_jitter, cfg.vp_jitter, pts.shape)
        pts[:, 0] = np.clip(pts[:, 0], box[0] + 0.4, box[2] - 0.4)
        pts[:, 1] = np.clip(pts[:, 1], box[1] + 0.4, box[3] - 0.4)
        pos.extend(pts)
        room.extend([r] * len(pts))
    for centre, (ra, _rb) in doors:
        pos.append(centre.copy())
        room.append(ra)
    pos = np.array(pos, np.float32)
    z = np.full((len(pos), 1), C.CAMERA_HEIGHT, np.float32)
    return np.concatenate([pos, z], 1), np.array(room, np.int32)


def _objects(rng, rooms, doors, vp_xy, cfg: HouseConfig, appearance: str = "v1"):
    pos, rad, zs, cls, col, own = [], [], [], [], [], []
    door_xy = np.array([d[0] for d in doors]) if doors else np.zeros((0, 2))
    for r, (box, t) in enumerate(rooms):
        area = (box[2] - box[0]) * (box[3] - box[1])
        n = max(1, int(rng.poisson(cfg.objects_per_10m2 * area / 10.0)))
        n = min(n, 7)
        if appearance == "v1":
            choices = ROOM_OBJECTS[t]
            names = [choices[0]] + [choices[i] for i in rng.integers(0, len(choices), size=n - 1)]
        else:
            names = app_lib.v2_objects(rng, t, n)
        for name in names:
            r0, z0, z1 = OBJECT_SHAPE[name]
            radius = r0 * rng.uniform(0.85, 1.15)
            for _attempt in range(30):
                if name in WALL_OBJECTS:
                    side = rng.integers(4)
                    inset = WALL_HALF + radius + 0.01  # flush with the face, never through the wall
                    if side < 2:
                        x = rng.uniform(box[0] + radius + 0.2, box[2] - radius - 0.2)
                        y = box[1] + inset if side == 0 else box[3] - inset
                    else:
                        y = rng.uniform(box[1] + radius + 0.2, box[3] - radius - 0.2)
                        x = box[0] + inset if side == 2 else box[2] - inset
                else:
                    lo_x, hi_x = box[0] + radius + 0.15, box[2] - radius - 0.15
                    lo_y, hi_y = box[1] + radius + 0.15, box[3] - radius - 0.15
                    if hi_x <= lo_x or hi_y <= lo_y:
                        continue
                    x, y = rng.uniform(lo_x, hi_x), rng.uniform(lo_y, hi_y)
                p = np.array([x, y])
                flat = z1 < 0.3
                if not flat and len(vp_xy) and np.min(np.linalg.norm(vp_xy - p, axis=1)) < radius + 0.45:
                    continue
                if len(door_xy) and np.min(np.linalg.norm(door_xy - p, axis=1)) < radius + 0.9:
                    continue
                if pos and not flat:
                    others = np.array(pos)
                    ok = [np.linalg.norm(others[i] - p) > rad[i] + radius + 0.1 or zs[i][1] < 0.3 for i in range(len(pos))]
                    if not all(ok):
                        continue
                pos.append(p)
                rad.append(radius)
                zs.append((z0, z1))
                cls.append(C.OBJECT_INDEX[name])
                col.append(int(rng.integers(C.NUM_COLOURS)))
                own.append(r)
                break
    return (
        np.array(pos, np.float32).reshape(-1, 2),
        np.array(rad, np.float32),
        np.array(zs, np.float32).reshape(-1, 2),
        np.array(cls, np.int32),
        np.array(col, np.int32),
        np.array(own, np.int32),
    )


def _connected(n: int, edges: np.ndarray) -> bool:
    parent = np.arange(n)

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in edges:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
    return len({find(i) for i in range(n)}) == 1


def _walkable_segments(a: np.ndarray, b: np.ndarray, rooms, doors, step: float = 0.1) -> np.ndarray:
    """[N] bool: every sample along segment a_n-b_n lies inside a room's inset box or a doorway.

    Face crossings are caught by ``line_of_sight``; this catches segments that run *inside* a wall's
    thickness (e.g. between two doorway viewpoints on the same wall), which cross no face.
    """
    boxes = [np.array([b[0] + WALL_HALF, b[1] + WALL_HALF, b[2] - WALL_HALF, b[3] - WALL_HALF]) for b, _ in rooms]
    half = DOOR_WIDTH / 2
    for centre, (ra, _rb) in doors:
        ba = rooms[ra][0]
        on_x = abs(centre[0] - ba[0]) < 1e-6 or abs(centre[0] - ba[2]) < 1e-6  # door in a wall x = const
        w = WALL_HALF + 0.02
        if on_x:
            boxes.append(np.array([centre[0] - w, centre[1] - half, centre[0] + w, centre[1] + half]))
        else:
            boxes.append(np.array([centre[0] - half, centre[1] - w, centre[0] + half, centre[1] + w]))
    boxes = np.stack(boxes)  # [Bx, 4]
    if len(a) == 0:
        return np.zeros(0, bool)
    n = int(np.ceil(np.linalg.norm(a - b, axis=-1).max() / step)) + 1
    t = np.linspace(0.0, 1.0, max(n, 2))
    pts = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]  # [N, S, 2]
    x, y = pts[..., 0, None], pts[..., 1, None]
    eps = 1e-4
    inside = ((x >= boxes[:, 0] - eps) & (x <= boxes[:, 2] + eps) & (y >= boxes[:, 1] - eps) & (y <= boxes[:, 3] + eps))
    return inside.any(-1).all(-1)


def _prune_unreachable(adj: np.ndarray, xy: np.ndarray, hfov_deg: float) -> np.ndarray:
    """Keep edge (i, j) only if low-level FORWARD can take it both ways from the 30-degree heading
    lattice (episodes start on it): from some lattice heading, j must be the neighbour of i nearest
    the view centre within the horizontal field of view. Removing edges only removes competitors,
    so the edges kept stay reachable.
    """
    diff = xy[None, :, :] - xy[:, None, :]
    bearing = np.arctan2(diff[..., 0], diff[..., 1])  # [i, j]
    lattice = np.radians(np.arange(C.NUM_HEADINGS) * C.HEADING_STEP)
    delta = np.abs((bearing[:, :, None] - lattice[None, None, :] + np.pi) % (2 * np.pi) - np.pi)  # [i, j, h]
    delta = np.where(adj[:, :, None] & (delta <= np.radians(hfov_deg) / 2), delta, np.inf)
    best = np.argmin(delta, axis=1)  # [i, h]
    seen = np.isfinite(delta.min(axis=1))
    keep = np.zeros_like(adj)
    ii, hh = np.nonzero(seen)
    keep[ii, best[ii, hh]] = True
    return adj & keep & keep.T


def generate_house(seed, cfg: HouseConfig = HouseConfig(), appearance: str = "v1") -> RawHouse:
    """One connected house, deterministic for ``seed`` (an int or a tuple of ints). ``appearance``: "v1" (walls
    coloured by room category, signature furniture: every earlier result) or "v2" (colours per room instance from
    one shared palette, overlapping furniture sets; see ``appearance``)."""
    app_lib.check_version(appearance)
    seq = np.random.SeedSequence(seed)
    for sub in seq.spawn(cfg.max_tries):
        rng = np.random.default_rng(sub)
        rooms, doors, _ = _floor_plan(rng, cfg)
        walls, wall_room = _walls(rooms, doors, DOOR_WIDTH)
        vp_pos, vp_room = _viewpoints(rng, rooms, doors, cfg)
        objs = _objects(rng, rooms, doors, vp_pos[:, :2], cfg, appearance)
        obj_pos, obj_radius, obj_z = objs[0], objs[1], objs[2]
        xy = vp_pos[:, :2]
        los = line_of_sight(xy, xy, walls, obj_pos, obj_radius, obj_z[:, 1])
        d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
        adj = los & (d <= cfg.max_edge) & ~np.eye(len(xy), dtype=bool)
        ci, cj = np.nonzero(np.triu(adj, 1))
        ok = _walkable_segments(xy[ci], xy[cj], rooms, doors)
        adj[ci[~ok], cj[~ok]] = False
        adj[cj[~ok], ci[~ok]] = False
        adj = _prune_unreachable(adj, xy, cfg.lowlevel_hfov)
        i, j = np.nonzero(np.triu(adj, 1))
        edges = np.stack([i, j], 1)
        if not _connected(len(xy), edges):
            continue
        room_type = np.array([C.ROOM_INDEX[t] for _, t in rooms], np.int32)
        # its own stream, so drawing colours never moves the floor plan's or the objects' draws
        app_rng = np.random.default_rng([int(w) for w in sub.generate_state(4)] + [0xA99E])
        return RawHouse(
            room_box=np.array([b for b, _ in rooms], np.float32),
            room_type=room_type,
            wall_seg=walls,
            wall_room=wall_room,
            door_pos=np.array([c for c, _ in doors], np.float32),
            door_rooms=np.array([p for _, p in doors], np.int32),
            obj_pos=obj_pos,
            obj_radius=obj_radius,
            obj_z=obj_z,
            obj_class=objs[3],
            obj_colour=objs[4],
            obj_room=objs[5],
            vp_pos=vp_pos,
            vp_room=vp_room,
            edges=edges.astype(np.int32),
            edge_len=d[i, j].astype(np.float32),
            appearance=app_lib.room_appearance(app_rng, room_type, appearance),
        )
    raise RuntimeError(f"house seed {seed}: no connected layout in {cfg.max_tries} tries")


# ----------------------------------------------------------------------------- padding


@dataclasses.dataclass(frozen=True)
class PadSizes:
    rooms: int
    walls: int
    doors: int
    objects: int
    viewpoints: int
    neighbours: int

    @staticmethod
    def of(raws: list[RawHouse]) -> "PadSizes":
        return PadSizes(
            rooms=max(len(h.room_type) for h in raws),
            walls=max(len(h.wall_room) for h in raws),
            doors=max(max(len(h.door_rooms) for h in raws), 1),
            objects=max(max(len(h.obj_class) for h in raws), 1),
            viewpoints=max(len(h.vp_room) for h in raws),
            neighbours=max(graph.max_degree(len(h.vp_room), h.edges) for h in raws),
        )


def _pad(x: np.ndarray, n: int, fill=0):
    out = np.full((n,) + x.shape[1:], fill, x.dtype)
    out[: len(x)] = x
    return out


def pad_houses(raws: list[RawHouse], sizes: PadSizes | None = None) -> Houses:
    """Stack raw houses into one padded ``Houses`` (NumPy leaves) with geodesics computed under jit."""
    sizes = sizes or PadSizes.of(raws)
    cols = {k: [] for k in Houses.__dataclass_fields__}
    for h in raws:
        nv = len(h.vp_room)
        nbr, nmask, elen = graph.pad_adjacency(nv, h.edges, h.edge_len, sizes.viewpoints, sizes.neighbours)
        cols["room_box"].append(_pad(h.room_box, sizes.rooms))
        cols["room_type"].append(_pad(h.room_type, sizes.rooms))
        cols["room_mask"].append(_pad(np.ones(len(h.room_type), bool), sizes.rooms, False))
        app = h.appearance if h.appearance is not None else app_lib.v1_appearance(h.room_type)
        for k in app_lib.APPEARANCE_FIELDS:
            cols[k].append(_pad(np.asarray(app[k]), sizes.rooms, -1 if k.endswith(("colour", "material")) else 0))
        cols["wall_seg"].append(_pad(h.wall_seg, sizes.walls))
        cols["wall_room"].append(_pad(h.wall_room, sizes.walls))
        cols["wall_mask"].append(_pad(np.ones(len(h.wall_room), bool), sizes.walls, False))
        cols["door_pos"].append(_pad(h.door_pos, sizes.doors))
        cols["door_rooms"].append(_pad(h.door_rooms, sizes.doors))
        cols["door_mask"].append(_pad(np.ones(len(h.door_rooms), bool), sizes.doors, False))
        cols["obj_pos"].append(_pad(h.obj_pos, sizes.objects))
        cols["obj_radius"].append(_pad(h.obj_radius, sizes.objects))
        cols["obj_z"].append(_pad(h.obj_z, sizes.objects))
        cols["obj_class"].append(_pad(h.obj_class, sizes.objects))
        cols["obj_colour"].append(_pad(h.obj_colour, sizes.objects))
        cols["obj_room"].append(_pad(h.obj_room, sizes.objects))
        cols["obj_mask"].append(_pad(np.ones(len(h.obj_class), bool), sizes.objects, False))
        cols["vp_pos"].append(_pad(h.vp_pos, sizes.viewpoints))
        cols["vp_room"].append(_pad(h.vp_room, sizes.viewpoints, -1))
        cols["vp_mask"].append(_pad(np.ones(nv, bool), sizes.viewpoints, False))
        cols["nbr"].append(nbr)
        cols["nbr_mask"].append(nmask)
        cols["edge_len"].append(elen)
    arrays = {k: np.stack(v) for k, v in cols.items() if v}
    dist, nxt = graph.all_pairs_chunked(arrays["nbr"], arrays["nbr_mask"], arrays["edge_len"], arrays["vp_mask"])
    arrays["dist"] = dist.astype(np.float32)
    arrays["next_hop"] = nxt.astype(np.int32)
    return Houses(**arrays)
