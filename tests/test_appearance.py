"""Appearance v2 (vlnjax.env.world.appearance): the colour of a room says nothing about its category, its
contents do; v1 stays as it was; every rendered surface shade stays clear of the object colours."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from vlnjax.env import constants as C
from vlnjax.env.perception import render as R
from vlnjax.env.world import appearance as A
from vlnjax.env.world import house as house_lib

N_HOUSES = 40  # 20 to fit on, 20 held out: ~400 rooms


@pytest.fixture(scope="module")
def rooms():
    """Per appearance: (house index, room category, wall rgb, floor rgb, ceiling rgb, object classes) of every room
    of N_HOUSES generated houses."""
    out = {}
    for version in ("v1", "v2"):
        rows = []
        for i in range(N_HOUSES):
            h = house_lib.generate_house((3, 7, i), appearance=version)
            app = h.appearance
            for r, t in enumerate(h.room_type):
                rows.append((i, int(t), tuple(app["room_wall_rgb"][r]), tuple(app["room_floor_rgb"][r]),
                             tuple(app["room_ceiling_rgb"][r]), tuple(sorted(h.obj_class[h.obj_room == r]))))
        out[version] = rows
    return out


def _lookup_accuracy(rows, feature):
    """Held-out accuracy of the Bayes classifier of a discrete feature (the most frequent category per value,
    fitted on the first half of the houses; unseen values -> the majority class) and the majority baseline."""
    fit = [r for r in rows if r[0] < N_HOUSES // 2]
    test = [r for r in rows if r[0] >= N_HOUSES // 2]
    by_value = collections.defaultdict(collections.Counter)
    for r in fit:
        by_value[feature(r)][r[1]] += 1
    majority = collections.Counter(r[1] for r in fit).most_common(1)[0][0]
    pred = [by_value[feature(r)].most_common(1)[0][0] if feature(r) in by_value else majority for r in test]
    acc = float(np.mean([p == r[1] for p, r in zip(pred, test)]))
    base = float(np.mean([r[1] == majority for r in test]))
    return acc, base


def test_wall_colour_does_not_predict_the_room_in_v2_but_does_in_v1(rooms):
    acc1, base1 = _lookup_accuracy(rooms["v1"], lambda r: r[2])
    assert acc1 > 0.99 and base1 < 0.4  # v1: the wall colour names the room (the test can fail)
    for feature in (lambda r: r[2], lambda r: r[3], lambda r: r[4]):  # wall, floor, ceiling colour alone
        acc2, base2 = _lookup_accuracy(rooms["v2"], feature)
        assert acc2 <= base2 + 0.05, (acc2, base2)


def test_contents_predict_the_room_in_v2(rooms):
    """What is in a room is what tells its category now: a lookup on the set of object classes present beats the
    majority class by a wide margin (not perfectly: the sets overlap)."""
    rows = rooms["v2"]
    fit = [r for r in rows if r[0] < N_HOUSES // 2]
    test = [r for r in rows if r[0] >= N_HOUSES // 2]

    def bits(r):
        return np.bincount(np.asarray(r[5], np.int64), minlength=C.NUM_OBJECT_CLASSES) > 0

    # Bernoulli naive Bayes on which classes are present (Laplace-smoothed), fitted on the first half
    x = np.array([bits(r) for r in fit], np.float64)
    y = np.array([r[1] for r in fit])
    prior = np.log(np.bincount(y, minlength=C.NUM_ROOM_TYPES) + 1.0)
    p = np.stack([(x[y == t].sum(0) + 1.0) / ((y == t).sum() + 2.0) for t in range(C.NUM_ROOM_TYPES)])
    xt = np.array([bits(r) for r in test], np.float64)
    score = prior + xt @ np.log(p).T + (1 - xt) @ np.log(1 - p).T
    acc = float((score.argmax(1) == np.array([r[1] for r in test])).mean())
    base = float(np.mean([r[1] == np.bincount(y).argmax() for r in test]))
    assert acc > base + 0.3, (acc, base)
    assert acc < 0.95, acc  # not a giveaway either: the sets overlap
    by_type = collections.defaultdict(set)
    for r in rooms["v2"]:
        by_type[r[1]].update(r[5])
    chair = C.OBJECT_INDEX["chair"]
    for t in ("kitchen", "dining room", "office"):  # realistic overlap
        assert chair in by_type[C.ROOM_INDEX[t]]


def test_v1_fields_are_the_category_colours(rooms):
    h = house_lib.generate_house((3, 7, 0))
    np.testing.assert_array_equal(h.appearance["room_wall_rgb"], np.asarray(C.ROOM_RGB, np.float32)[h.room_type])
    assert (h.appearance["room_wall_colour"] == -1).all() and (h.appearance["room_wall_pattern"] == 0).all()
    hs = house_lib.pad_houses([h])
    assert hs.room_wall_rgb.shape == hs.room_box.shape[:2] + (3,) and hs.room_wall_colour.dtype == np.int32
    v2 = house_lib.generate_house((3, 7, 0), appearance="v2")
    names = v2.appearance["room_wall_colour"]
    assert names.min() >= 0 and names.max() < len(C.WALL_COLOURS)
    with pytest.raises(ValueError, match="appearance"):
        house_lib.generate_house((3, 7, 0), appearance="v3")


def test_every_surface_shade_is_clear_of_the_object_palette():
    """The classical detector thresholds object colours at 0.02 per channel: no wall / floor / ceiling shade of the
    v2 palettes (shading x pattern factors) may come within 0.04 of an object colour or its cap shade."""
    obj = np.asarray(C.COLOUR_RGB)
    obj = np.concatenate([obj, obj * R.CAP_SHADE])
    shades = [np.asarray(c) * w * p for c in C.WALL_RGB for w in (1.0, R.WALL_SHADE_X) for p in C.WALL_PATTERN_SHADE]
    shades += [np.asarray(c) * R.FLOOR_SHADE * p for c, k in zip(C.FLOOR_RGB, C.FLOOR_PATTERN)
               for p in (1.0, C.FLOOR_PATTERN_SHADE[k])]
    shades += [np.asarray(c) * R.CEILING_SHADE for c in C.CEILING_RGB]
    gap = min(np.abs(obj - s).max(-1).min() for s in shades)
    assert gap >= 0.04, gap
    assert len(C.WALL_RGB) == len(C.WALL_COLOURS) and len(C.FLOOR_RGB) == len(C.FLOOR_MATERIALS)
    assert len(C.FLOOR_PATTERN) == len(C.FLOOR_MATERIALS) and len(C.CEILING_RGB) == len(C.CEILING_COLOURS)
    assert set(A.FURNITURE_V2) == set(C.ROOM_TYPES)


def test_tier1_classical_room_from_furniture():
    """Tier 1 on v2 houses names the room from the classes it detects (the floor colour says nothing there)."""
    from vlnjax.agents.modular import detectors as Det

    def room_of(*names):
        present = np.zeros((C.NUM_VIEWS, C.NUM_OBJECT_CLASSES, C.NUM_COLOURS), np.float32)
        for n in names:
            present[3, C.OBJECT_INDEX[n], 2] = 1.0
        p = np.asarray(Det.classical_room_from_objects(present.reshape(C.NUM_VIEWS, -1)))
        assert abs(p.sum() - 1) < 1e-5
        return C.ROOM_TYPES[int(p.argmax())]

    assert room_of("bed", "lamp") == "bedroom"
    assert room_of("toilet", "sink") == "bathroom"
    assert room_of("stove", "fridge", "sink") == "kitchen"
    assert room_of("desk", "chair", "bookshelf") == "office"
    v1 = house_lib.pad_houses([house_lib.generate_house((3, 7, 0))])
    v2 = house_lib.pad_houses([house_lib.generate_house((3, 7, 0), appearance="v2")])
    assert Det.default_config(v1).room_cue == "floor" and Det.default_config(v2).room_cue == "objects"
