"""How rooms look and what they hold, per appearance version (``APPEARANCES``).

- ``v1`` (every result before the realistic benchmark): walls, floors and ceilings take the colour of the room's
  *category* (``constants.ROOM_RGB``), plain; the furniture of a room type is ``house.ROOM_OBJECTS`` with its first
  (signature) object always present. The pixels name the room.
- ``v2``: wall colour, wall pattern, floor material and ceiling colour are drawn per room *instance*, uniformly and
  independently of its category, from the palettes in ``constants`` (``WALL_COLOURS`` ...), shared by every room
  type. What makes a kitchen a kitchen is its furniture (``FURNITURE_V2``: typed sets with realistic overlap,
  chairs in kitchens, dining rooms and offices), its size and its neighbours.

``room_appearance(rng, room_types, version)`` returns the per-room fields the house pytree stores
(``APPEARANCE_FIELDS``; ``-1`` names in v1) and ``v2_objects`` the object names of one room.
"""

from __future__ import annotations

import numpy as np

from vlnjax.env import constants as C

# Houses / RawHouse field -> (dtype, trailing shape). RGB in [0, 1]; patterns index WALL_PATTERNS / FLOOR_PATTERNS;
# names index WALL_COLOURS / FLOOR_MATERIALS / CEILING_COLOURS (-1: v1, coloured by category, no name).
APPEARANCE_FIELDS = {
    "room_wall_rgb": (np.float32, (3,)),
    "room_floor_rgb": (np.float32, (3,)),
    "room_ceiling_rgb": (np.float32, (3,)),
    "room_wall_pattern": (np.int32, ()),
    "room_floor_pattern": (np.int32, ()),
    "room_wall_colour": (np.int32, ()),
    "room_floor_material": (np.int32, ()),
    "room_ceiling_colour": (np.int32, ()),
}

# v2 furniture: per room type, (core items each present with its probability, in order), then extra items drawn
# uniformly (with replacement) until the room holds its area's share of objects. Overlap is deliberate: no single
# object class names a room (a sink is in kitchens and bathrooms, a desk in offices and bedrooms, chairs and
# tables almost everywhere); the sets together do, as in real houses.
FURNITURE_V2 = {
    "bathroom": ((("toilet", 0.9), ("sink", 0.9), ("bathtub", 0.5), ("mirror", 0.5)),
                 ("cabinet", "plant", "rug", "lamp", "painting", "mirror")),
    "bedroom": ((("bed", 0.95), ("lamp", 0.5)),
                ("cabinet", "desk", "chair", "painting", "rug", "mirror", "tv", "bookshelf", "plant", "lamp")),
    "dining room": ((("table", 0.9), ("chair", 0.9), ("chair", 0.8), ("chair", 0.6)),
                    ("cabinet", "painting", "plant", "lamp", "rug", "bench", "chair")),
    "hallway": ((), ("painting", "plant", "bench", "lamp", "rug", "cabinet", "mirror")),
    "kitchen": ((("counter", 0.85), ("stove", 0.75), ("fridge", 0.75), ("sink", 0.6)),
                ("table", "chair", "cabinet", "plant", "lamp", "counter", "chair")),
    "living room": ((("sofa", 0.85), ("tv", 0.5), ("table", 0.5)),
                    ("lamp", "plant", "rug", "piano", "bookshelf", "painting", "chair", "cabinet", "sofa")),
    "lobby": ((("bench", 0.5),), ("plant", "painting", "rug", "lamp", "mirror", "table", "chair", "cabinet")),
    "office": ((("desk", 0.9), ("chair", 0.85), ("bookshelf", 0.5)),
               ("lamp", "plant", "painting", "cabinet", "table", "sofa", "bookshelf", "chair")),
    "outdoors": ((("plant", 0.8),), ("bench", "table", "chair", "plant")),
    "stairs": ((), ("painting", "plant", "lamp")),
    "other room": ((), ("cabinet", "bookshelf", "chair", "table", "plant", "piano", "painting", "desk", "sofa", "tv",
                        "lamp")),
}
MAX_OBJECTS_PER_ROOM = 7


def v1_appearance(room_types) -> dict:
    """The v1 fields of rooms of categories ``room_types [R]``: colour by category, plain, no names."""
    t = np.asarray(room_types, np.int64)
    rgb = np.asarray(C.ROOM_RGB, np.float32)[t].reshape(len(t), 3)
    minus = np.full(len(t), -1, np.int32)
    zero = np.zeros(len(t), np.int32)
    return {"room_wall_rgb": rgb, "room_floor_rgb": rgb.copy(), "room_ceiling_rgb": rgb.copy(),
            "room_wall_pattern": zero, "room_floor_pattern": zero.copy(), "room_wall_colour": minus,
            "room_floor_material": minus.copy(), "room_ceiling_colour": minus.copy()}


def v2_appearance(rng: np.random.Generator, n_rooms: int) -> dict:
    """``n_rooms`` rooms' v2 fields, drawn uniformly from the shared palettes (the category is not an input)."""
    wall = rng.integers(len(C.WALL_COLOURS), size=n_rooms).astype(np.int32)
    wpat = rng.integers(len(C.WALL_PATTERNS), size=n_rooms).astype(np.int32)
    floor = rng.integers(len(C.FLOOR_MATERIALS), size=n_rooms).astype(np.int32)
    ceil = rng.integers(len(C.CEILING_COLOURS), size=n_rooms).astype(np.int32)
    return {"room_wall_rgb": np.asarray(C.WALL_RGB, np.float32)[wall].reshape(n_rooms, 3),
            "room_floor_rgb": np.asarray(C.FLOOR_RGB, np.float32)[floor].reshape(n_rooms, 3),
            "room_ceiling_rgb": np.asarray(C.CEILING_RGB, np.float32)[ceil].reshape(n_rooms, 3),
            "room_wall_pattern": wpat, "room_floor_pattern": np.asarray(C.FLOOR_PATTERN, np.int32)[floor],
            "room_wall_colour": wall, "room_floor_material": floor, "room_ceiling_colour": ceil}


def room_appearance(rng: np.random.Generator, room_types, version: str) -> dict:
    check_version(version)
    if version == "v1":
        return v1_appearance(room_types)
    return v2_appearance(rng, len(room_types))


def v2_objects(rng: np.random.Generator, room_type: str, n: int) -> list[str]:
    """Object names of one v2 room that should hold about ``n`` objects (at most ``MAX_OBJECTS_PER_ROOM``): each
    core item with its probability, then uniform extras up to ``n``."""
    core, extra = FURNITURE_V2[room_type]
    names = [name for name, p in core if rng.random() < p]
    while len(names) < n:
        names.append(extra[int(rng.integers(len(extra)))])
    return names[:MAX_OBJECTS_PER_ROOM]


def check_version(version: str) -> None:
    if version not in C.APPEARANCES:
        raise ValueError(f"appearance must be one of {list(C.APPEARANCES)}, got {version!r}")
