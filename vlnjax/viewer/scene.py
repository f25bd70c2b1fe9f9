"""A house and an episode as the JSON the page draws (host side, NumPy; every number a plain float / int).

``house_json(data, h)``::

    {index, scan, bounds [x0, y0, x1, y1] metres, rooms [{box, type, name, rgb}], walls [[x0, y0, x1, y1]],
     doors [[x, y]], objects [{x, y, r, z0, z1, cls, colour, rgb}], viewpoints [{id, x, y, z, room, room_name}],
     edges [[i, j]] (i < j), neighbours [[j, ...]] per viewpoint (slot order, the panoramic action order)}

Colours are those of the top-down maps (``vlnjax.report.maps``: ``constants.ROOM_RGB`` by room category,
``constants.COLOUR_RGB`` by object colour). ``episode_json`` gives the reference path, the goal, the start heading,
the instruction text and its tokens as the model reads them (``tokenizer.tokenize``; textual attention is over these).
"""

from __future__ import annotations

import math

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.language import tokenizer as tok_lib


def hex_rgb(rgb) -> str:
    return "#" + "".join(f"{int(round(255 * float(c))):02x}" for c in rgb)


def _r(x, nd: int = 3) -> float:
    return round(float(x), nd)


def room_name_of(houses, h: int, node: int) -> str:
    """The room category name of viewpoint ``node`` of house ``h`` ('' where unknown)."""
    r = int(houses.vp_room[h, node])
    if r < 0 or not bool(houses.room_mask[h, r]):
        return ""
    return C.ROOM_TYPES[int(houses.room_type[h, r])]


def num_viewpoints(houses, h: int) -> int:
    return int(np.asarray(houses.vp_mask[h]).sum())


def neighbours(houses, h: int, node: int) -> list[tuple[int, int]]:
    """[(slot, neighbour node)] of the real neighbour slots of ``node`` (slot = the panoramic action index)."""
    nb, m = np.asarray(houses.nbr[h, node]), np.asarray(houses.nbr_mask[h, node])
    return [(k, int(nb[k])) for k in range(len(nb)) if m[k]]


def heading_to(houses, h: int, a: int, b: int) -> float:
    """R2R heading (radians clockwise from +y, in [0, 2 pi)) from viewpoint a to b: atan2(dx, dy)."""
    d = np.asarray(houses.vp_pos[h, b], np.float64) - np.asarray(houses.vp_pos[h, a], np.float64)
    return math.atan2(d[0], d[1]) % (2 * math.pi)


def house_json(data, h: int) -> dict:
    hs = data.houses
    ids = data.scans.viewpoint_ids[h]
    rooms, boxes = [], []
    for r in range(hs.room_box.shape[1]):
        if not hs.room_mask[h, r]:
            continue
        t = int(hs.room_type[h, r])
        box = [_r(v) for v in hs.room_box[h, r]]
        boxes.append(box)
        rooms.append({"box": box, "type": t, "name": C.ROOM_TYPES[t], "rgb": hex_rgb(C.ROOM_RGB[t])})
    walls = [[_r(v) for v in hs.wall_seg[h, w]] for w in range(hs.wall_seg.shape[1]) if hs.wall_mask[h, w]]
    doors = [[_r(v) for v in hs.door_pos[h, d]] for d in range(hs.door_pos.shape[1]) if hs.door_mask[h, d]]
    objects = []
    for o in range(hs.obj_pos.shape[1]):
        if not hs.obj_mask[h, o]:
            continue
        c = int(hs.obj_colour[h, o])
        objects.append({"x": _r(hs.obj_pos[h, o, 0]), "y": _r(hs.obj_pos[h, o, 1]), "r": _r(hs.obj_radius[h, o]),
                        "z0": _r(hs.obj_z[h, o, 0]), "z1": _r(hs.obj_z[h, o, 1]),
                        "cls": C.OBJECT_CLASSES[int(hs.obj_class[h, o])], "colour": C.COLOURS[c],
                        "rgb": hex_rgb(C.COLOUR_RGB[c])})
    n = num_viewpoints(hs, h)
    vps = []
    for v in range(n):
        x, y, z = (float(c) for c in hs.vp_pos[h, v])
        vps.append({"id": ids[v], "x": _r(x), "y": _r(y), "z": _r(z), "room": int(hs.vp_room[h, v]),
                    "room_name": room_name_of(hs, h, v)})
    nbrs = [[j for _, j in neighbours(hs, h, v)] for v in range(n)]
    edges = sorted({(min(i, j), max(i, j)) for i in range(n) for j in nbrs[i] if i != j})
    pts = np.array([[p["x"], p["y"]] for p in vps] or [[0.0, 0.0]])
    if boxes:
        b = np.array(boxes)
        bounds = [float(b[:, 0].min()), float(b[:, 1].min()), float(b[:, 2].max()), float(b[:, 3].max())]
    else:  # a graph without a floor plan (real R2R scans): the viewpoints' extent
        bounds = [float(pts[:, 0].min()) - 1, float(pts[:, 1].min()) - 1, float(pts[:, 0].max()) + 1,
                  float(pts[:, 1].max()) + 1]
    return {"index": h, "scan": data.scans.scans[h], "bounds": [_r(v) for v in bounds], "rooms": rooms,
            "walls": walls, "doors": doors, "objects": objects, "viewpoints": vps, "edges": [list(e) for e in edges],
            "neighbours": nbrs, "floor_plan": bool(boxes)}


def instruction_words(vocab, text: str) -> list[dict]:
    """The tokens the model reads, in attention order: [{w, known}] (``<bos>`` first when the vocabulary adds it,
    ``<eos>`` last, cut to ``max_len`` as ``Vocab.encode_one``)."""
    words = tok_lib.tokenize(text)
    room = vocab.max_len - 1 - int(vocab.add_bos)
    out = [{"w": tok_lib.BOS, "known": True}] if vocab.add_bos else []
    out += [{"w": w, "known": w in vocab.index} for w in words[:room]]
    return out + [{"w": tok_lib.EOS, "known": True}]


def split_texts(data, split: str) -> list[str]:
    """The instruction text of every row of a split, in row order (``R2RTasks.per_instruction``)."""
    return list(data.split(split).tasks.per_instruction()[2])


def episode_json(data, split: str, row: int, text: str) -> dict:
    """One instruction-level row of a split (``SplitData``) with its instruction ``text``."""
    s = data.split(split)
    ep = s.episodes
    n = int(ep.path_len[row])
    known = bool(s.goal_known[row])
    return {"split": split, "row": row, "instr_id": s.instr_ids[row], "house": int(ep.house[row]),
            "scan": data.scans.scans[int(ep.house[row])], "start": int(ep.start[row]),
            "goal": int(ep.goal[row]) if known else None, "goal_known": known,
            "path": [int(v) for v in np.asarray(ep.path[row])[:n]] if known else [int(ep.start[row])],
            "heading": _r(ep.heading[row], 5), "distance": _r(ep.distance[row]) if known else None,
            "instruction": text, "words": instruction_words(data.vocab, text),
            "success_radius": C.SUCCESS_RADIUS}
