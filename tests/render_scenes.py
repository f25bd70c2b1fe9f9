"""Hand-made scenes for the renderer / feature tests: rooms, doors and objects placed by hand.

``scene_stack(scenes)`` pads every scene to the same sizes (``SIZES``) so one compiled renderer serves
them all.
"""

from __future__ import annotations

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.world import house as house_lib

SIZES = house_lib.PadSizes(rooms=3, walls=16, doors=2, objects=4, viewpoints=2, neighbours=1)


def scene(rooms, doors=(), objects=(), vp=((1.0, 1.0), (2.0, 1.0))):
    """A RawHouse.

    rooms: [(x0, y0, x1, y1, room type name)]; doors: [((x, y), (room a, room b))];
    objects: [(x, y, radius, z0, z1, class name, colour name)]; vp: two viewpoint (x, y).
    """
    rl = [(np.array(r[:4], np.float64), r[4]) for r in rooms]
    dl = [(np.array(c, np.float64), tuple(p)) for c, p in doors]
    walls, wall_room = house_lib._walls(rl, dl, house_lib.DOOR_WIDTH)
    o = list(objects)
    vp = np.array(vp, np.float32)
    return house_lib.RawHouse(
        room_box=np.array([r[:4] for r in rooms], np.float32),
        room_type=np.array([C.ROOM_INDEX[r[4]] for r in rooms], np.int32),
        wall_seg=walls,
        wall_room=wall_room,
        door_pos=np.array([c for c, _ in doors], np.float32).reshape(-1, 2),
        door_rooms=np.array([p for _, p in doors], np.int32).reshape(-1, 2),
        obj_pos=np.array([[x[0], x[1]] for x in o], np.float32).reshape(-1, 2),
        obj_radius=np.array([x[2] for x in o], np.float32),
        obj_z=np.array([[x[3], x[4]] for x in o], np.float32).reshape(-1, 2),
        obj_class=np.array([C.OBJECT_INDEX[x[5]] for x in o], np.int32),
        obj_colour=np.array([C.COLOUR_INDEX[x[6]] for x in o], np.int32),
        obj_room=np.zeros(len(o), np.int32),
        vp_pos=np.concatenate([vp, np.full((len(vp), 1), C.CAMERA_HEIGHT, np.float32)], 1),
        vp_room=np.zeros(len(vp), np.int32),
        edges=np.array([[0, 1]], np.int32),
        edge_len=np.array([float(np.linalg.norm(vp[0] - vp[1]))], np.float32),
    )


def scene_stack(scenes):
    return house_lib.pad_houses(list(scenes), SIZES)
