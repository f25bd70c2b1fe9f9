"""Speaker v2: statistics on a small config, landmarks visible (renderer), relations true (geometry recomputed here),
noise, determinism, lexicon consistency. Everything is checked from the house arrays, not the speaker's tables."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from vlnjax.env import constants as C
from vlnjax.env.language import speaker
from vlnjax.env.language.speaker import lexicon as L
from vlnjax.env.language.speaker import objects as O
from vlnjax.env.language.speaker import reading
from vlnjax.env.perception import render as R
from vlnjax.env.world import dataset

V2 = speaker.SpeakerConfig(version="v2")


def _build(name, **kw):
    return dataset.build(dataset.get_config(name, with_features=False, with_language=False, **kw))


@pytest.fixture(scope="module")
def tiny():
    return _build("tiny")


@pytest.fixture(scope="module")
def spoken(tiny):
    """(episodes, texts, infos) of every split of tiny, v2."""
    out = []
    for ep in tiny.splits.values():
        texts, infos = speaker.generate_instructions(tiny.houses, ep, V2, return_info=True)
        out.append((ep, texts, infos))
    return out


def _words(t):
    return re.findall(r"[a-z]+", t.lower())


# ----------------------------------------------------------------------------- statistics


def test_length_vocabulary_and_variety_on_a_small_config():
    ds = _build("small", train_episodes=400, val_seen_episodes=8, val_unseen_episodes=8, test_episodes=8)
    texts = speaker.generate_instructions(ds.houses, ds.splits["train"], V2)
    flat = [t for row in texts for t in row]
    n = np.array([len(_words(t)) for t in flat])
    vocab = {w for t in flat for w in _words(t)}
    assert all(len(set(row)) == 3 for row in texts)  # three instructions per path, phrased differently
    assert 25.0 <= n.mean() <= 32.0, n.mean()
    assert n.std() >= 7.0 and n.max() <= V2.words_max and n.min() >= 5
    assert len(vocab) >= 800, len(vocab)  # 927 on these 1,200 instructions; the r2r train split's 14k reach ~1,570
    sentences = np.mean([len([s for s in re.split(r"[.!?]", t) if s.strip()]) for t in flat])
    assert 1.8 <= sentences <= 3.5


def test_deterministic_and_independent_of_episode_order(tiny):
    ep = tiny.splits["val_seen"]
    a = speaker.generate_instructions(tiny.houses, ep, V2)
    assert a == speaker.generate_instructions(tiny.houses, ep, V2)
    assert a != speaker.generate_instructions(tiny.houses, ep, dataclasses.replace(V2, seed=1))
    assert speaker.generate_instructions(tiny.houses, ep.index(np.array([3, 1])), V2) == [a[3], a[1]]


# ----------------------------------------------------------------------------- visibility (renderer)


def _path(houses, ep, i):
    h = int(ep.house[i])
    nodes = np.asarray(ep.path[i, : ep.path_len[i]])
    return h, nodes, np.asarray(houses.vp_pos[h])[nodes, :2].astype(np.float64)


def _aim(houses, h, xy, o):
    """Pose at camera xy looking at object o (heading at its centre, elevation at its height range)."""
    d = houses.obj_pos[h, o] - xy
    dist = max(float(np.hypot(*d)) - 0.5 * float(houses.obj_radius[h, o]), 0.05)
    z0, z1 = houses.obj_z[h, o]
    zc = float(np.clip(C.CAMERA_HEIGHT, z0, z1)) if z1 > 0.3 else float(z1)
    el = float(np.clip(math.atan2(zc - C.CAMERA_HEIGHT, dist), -0.5, 0.5))
    return [xy[0], xy[1], C.CAMERA_HEIGHT, math.atan2(d[0], d[1]), el]


def _rendered(houses, triples, cfg=R.RenderConfig(height=32, width=32)):
    """[len(triples)] pixels of object o in the view from (house, xy) aimed at it."""
    poses = np.array([_aim(houses, h, xy, o) for h, xy, o in triples], np.float32)
    idx = np.array([h for h, _, _ in triples], np.int32)
    view = R.render(houses, idx, poses, cfg)
    return np.array([(view.obj[k] == o).sum() for k, (_, _, o) in enumerate(triples)])


def test_every_named_landmark_is_visible_from_the_path_in_the_renderer(spoken, tiny):
    houses = tiny.houses
    want = {}  # (house, object) -> path nodes' xy
    for ep, _, infos in spoken:
        for i, row in enumerate(infos):
            h, _, xy = _path(houses, ep, i)
            for info in row:
                for o in info.landmarks:
                    want.setdefault((h, o), {tuple(p) for p in xy}).update(tuple(p) for p in xy)
    assert len(want) > 100
    # first the path node nearest the object, then the rest for those not seen from there
    first = [(h, np.array(min(pts, key=lambda p: np.hypot(*(np.array(p) - houses.obj_pos[h, o])))), o)
             for (h, o), pts in want.items()]
    pix = _rendered(houses, first)
    missing = [k for k, n in zip(want, pix) if n == 0]
    if missing:
        rest = [(h, np.array(p), o) for (h, o) in missing for p in want[(h, o)]]
        seen = {}
        for (h, _, o), n in zip(rest, _rendered(houses, rest)):
            seen[(h, o)] = seen.get((h, o), 0) + int(n)
        missing = [k for k in missing if seen[k] == 0]
    assert not missing, f"named but not visible from any node of the path: {missing[:5]}"


def _phrase_index():
    """The v2 lexicon's reverse index (word knowledge, not the speaker's record of what it meant)."""
    return reading.index()


def _mentions(text, idx, longest):
    return reading.mentions(text)


def test_object_words_in_the_text_name_visible_objects_with_their_colour(spoken, tiny):
    """Reading the text with the lexicon alone: every object noun (with the colour word right before it, if any) is
    the class (and colour) of an object the speaker named, and those were checked visible above."""
    houses = tiny.houses
    idx, longest = _phrase_index()
    checked = 0
    for ep, texts, infos in spoken:
        for i, (row, inf) in enumerate(zip(texts, infos)):
            h = int(ep.house[i])
            for text, info in zip(row, inf):
                named = {(int(houses.obj_class[h, o]), int(houses.obj_colour[h, o])) for o in info.landmarks}
                ms = _mentions(text, idx, longest)
                for k, ((kind, val), pos) in enumerate(ms):
                    if kind != "obj":
                        continue
                    prev = ms[k - 1] if k else None
                    colour = prev[0][1] if prev and prev[0][0] == "colour" and pos - prev[1] <= 3 else None
                    ok = any(c == val and (colour is None or col == colour) for c, col in named)
                    assert ok, f"{C.OBJECT_CLASSES[val]} ({colour}) is not an object it named: {text}"
                    checked += 1
    assert checked > 150


def test_rooms_named_are_on_the_path_or_seen_from_it(spoken, tiny):
    houses = tiny.houses
    idx, longest = _phrase_index()
    for ep, texts, infos in spoken:
        for i, (row, inf) in enumerate(zip(texts, infos)):
            h, nodes, _ = _path(houses, ep, i)
            on = {int(houses.vp_room[h, v]) for v in nodes}
            dm = houses.door_mask[h]
            for v in nodes:  # both rooms of every doorway viewpoint on the path
                d = np.linalg.norm(houses.door_pos[h][dm] - houses.vp_pos[h, v, :2], axis=-1)
                if len(d) and d.min() < 0.05:
                    on.update(int(r) for r in houses.door_rooms[h][dm][d.argmin()])
            for text, info in zip(row, inf):
                allowed = set(on) | {c.room for c in info.claims if c.kind in ("door_past", "door", "goal_door")}
                allowed |= {int(houses.obj_room[h, o]) for o in info.landmarks}
                assert set(info.rooms) <= allowed, text
                types = {int(houses.room_type[h, r]) for r in allowed if r >= 0}
                for (kind, val), _ in _mentions(text, idx, longest):
                    if kind == "room":
                        assert val in types, f"{C.ROOM_TYPES[val]} is not on or beside the path: {text}"


# ----------------------------------------------------------------------------- relations (geometry recomputed)


def _side(d, rel):
    return 1 if d[1] * rel[0] - d[0] * rel[1] > 0 else -1


def _proj(p, a, b):
    e = b - a
    t = float(np.dot(p - a, e) / max(np.dot(e, e), 1e-12))
    return t, float(np.linalg.norm(p - (a + t * e)))


def _turn(xy, heading, k):
    """Signed degrees of the turn at path node k (relative to the start heading at k = 0)."""
    out = math.degrees(math.atan2(*(xy[k + 1] - xy[k])))
    inn = math.degrees(heading) if k == 0 else math.degrees(math.atan2(*(xy[k] - xy[k - 1])))
    return (out - inn + 180.0) % 360.0 - 180.0


def check_claim(c, houses, h, xy, heading) -> bool:
    """Whether claim c holds in house h for the path xy [N, 2] (NumPy only)."""
    P, R_, cls = houses.obj_pos[h], houses.obj_radius[h], houses.obj_class[h]
    ob = c.objects
    gap = lambda o, p: float(np.linalg.norm(P[o] - p) - R_[o])  # noqa: E731
    g = xy[-1]
    fdir = xy[-1] - xy[-2]
    if c.kind in ("past", "between", "cross"):
        a, b = xy[c.edge], xy[c.edge + 1]
        res = []
        for o in ob:
            t, lat = _proj(P[o], a, b)
            res.append((0.0 < t < 1.0, lat - R_[o], _side(b - a, P[o] - a)))
        if c.kind == "cross":
            return res[0][0] and res[0][1] < 0 and cls[ob[0]] == C.OBJECT_INDEX["rug"]
        if c.kind == "between":
            return all(r[0] and r[1] <= 1.6 for r in res) and res[0][2] != res[1][2]
        return res[0][0] and res[0][1] <= 1.6 and (c.side == 0 or res[0][2] == c.side)
    if c.kind == "towards":
        a, b = xy[c.edge], xy[c.node]
        cos = np.dot(P[ob[0]] - a, b - a) / (np.linalg.norm(P[ob[0]] - a) * np.linalg.norm(b - a))
        return cos >= math.cos(math.radians(21)) and gap(ob[0], b) <= 2.6
    if c.kind == "turn_at":
        return gap(ob[0], xy[c.node]) <= 1.9
    if c.kind == "side_turn":
        t = _turn(xy, heading, c.node)
        return abs(t) >= 20.0 and (1 if t > 0 else -1) == c.side
    if c.kind == "door_past":
        d = houses.door_pos[h, c.count]
        t, lat = _proj(d, xy[c.edge], xy[c.edge + 1])
        return (0 < t < 1 and lat <= 1.7 and c.room in houses.door_rooms[h, c.count]
                and _side(xy[c.edge + 1] - xy[c.edge], d - xy[c.edge]) == c.side)
    if c.kind == "door":
        dm = houses.door_mask[h]
        door = np.linalg.norm(houses.door_pos[h][dm] - xy[c.edge], axis=-1).argmin()
        hall = [r for r in houses.door_rooms[h][dm][door] if houses.room_type[h, r] == C.ROOM_INDEX["hallway"]]
        dirn = xy[c.edge - 1] - xy[c.node]
        dirn = dirn / np.linalg.norm(dirn)
        along_d = float(np.dot(houses.door_pos[h][dm][door] - xy[c.node], dirn))
        n = 0
        for k in np.nonzero(dm)[0]:
            r = houses.door_pos[h, k] - xy[c.node]
            if hall[0] in houses.door_rooms[h, k] and abs(dirn[1] * r[0] - dirn[0] * r[1]) >= 0.5 \
                    and _side(dirn, r) == c.side and 0.0 < np.dot(r, dirn) <= along_d + 1e-6:
                n += 1
        return n == c.count and _side(dirn, houses.door_pos[h][dm][door] - xy[c.node]) == c.side
    if c.kind == "at_goal":
        o = ob[0]
        rel = P[o] - g
        ang = math.degrees(math.acos(np.clip(np.dot(rel, fdir) / (np.linalg.norm(rel) * np.linalg.norm(fdir)), -1, 1)))
        r = c.relation
        if r == "next to":
            return gap(o, g) <= 1.2
        if r == "near":
            return gap(o, g) <= 2.3
        if r == "in front of":
            return ang <= 36 and gap(o, g) <= 2.1
        if r == "before":
            return ang <= 31 and 1.0 < gap(o, g) <= 3.6
        if r in ("left", "right"):
            return 49 <= ang <= 131 and gap(o, g) <= 2.1 and _side(fdir, rel) == (1 if r == "right" else -1)
        if r == "past":
            t, lat = _proj(P[o], xy[-2], g)
            return 0.29 < t < 0.96 and lat - R_[o] <= 1.6
        if r == "on":
            return cls[o] == C.OBJECT_INDEX["rug"] and gap(o, g) <= -0.19
        if r == "between":
            t, lat = _proj(g, P[ob[0]], P[ob[1]])
            return 0.19 < t < 0.81 and lat <= 0.81
    if c.kind == "goal_door":
        d = np.linalg.norm(houses.door_pos[h] - g, axis=-1)
        k = int(np.argmin(np.where(houses.door_mask[h], d, np.inf)))
        return d[k] < 0.05 and c.room in houses.door_rooms[h, k]
    if c.kind == "hall_end":
        box, types = houses.room_box[h], houses.room_type[h]
        for r in np.nonzero(houses.room_mask[h] & (types == C.ROOM_INDEX["hallway"]))[0]:
            b = box[r]
            if b[0] - 1e-3 <= g[0] <= b[2] + 1e-3 and b[1] - 1e-3 <= g[1] <= b[3] + 1e-3:
                ax = 0 if b[2] - b[0] >= b[3] - b[1] else 1
                end = b[2 + ax] if fdir[ax] > 0 else b[ax]
                if abs(end - g[ax]) <= 2.01 and abs(fdir[ax]) >= 0.7 * np.linalg.norm(fdir):
                    return True
        return False
    if c.kind == "middle":
        b = houses.room_box[h, c.room]
        return np.hypot(g[0] - (b[0] + b[2]) / 2, g[1] - (b[1] + b[3]) / 2) <= min(1.0, 0.2 * min(b[2] - b[0], b[3] - b[1])) + 1e-3
    if c.kind == "just_inside":
        dm = houses.door_mask[h] & (houses.door_rooms[h] == c.room).any(-1)
        return bool(len(houses.door_pos[h][dm])) and np.linalg.norm(houses.door_pos[h][dm] - g, axis=-1).min() <= 2.01
    if c.kind in ("start_near", "start_facing", "start_behind"):
        rel = P[ob[0]] - xy[0]
        a = (math.degrees(math.atan2(rel[0], rel[1]) - heading) + 180.0) % 360.0 - 180.0
        return {"start_near": gap(ob[0], xy[0]) <= 1.05, "start_facing": abs(a) <= 21 and np.linalg.norm(rel) <= 5.1,
                "start_behind": abs(a) >= 149 and np.linalg.norm(rel) <= 4.1}[c.kind]
    if c.kind == "room_has":
        return int(houses.obj_room[h, ob[0]]) == c.room
    if c.kind == "room_look":  # appearance v2: the rendered wall colour / floor material / wall pattern
        field = {"wall": "room_wall_colour", "floor": "room_floor_material", "pattern": "room_wall_pattern"}[c.relation]
        return int(np.asarray(getattr(houses, field))[h, c.room]) == c.count
    if c.kind == "room_count":
        same = houses.obj_mask[h] & (houses.obj_room[h] == c.room) & (cls == cls[ob[0]])
        return int(same.sum()) == c.count == len(ob) and all(same[o] for o in ob)
    if c.kind == "obj_near":
        return float(np.linalg.norm(P[ob[0]] - P[ob[1]]) - R_[ob[0]] - R_[ob[1]]) <= 0.61
    if c.kind == "above":
        z = houses.obj_z[h]
        return (float(np.linalg.norm(P[ob[0]] - P[ob[1]]) - R_[ob[0]] - R_[ob[1]]) <= 0.36 and z[ob[1], 1] < z[ob[0], 0])
    if c.kind == "compare":
        others = R_[list(ob[1:])]
        return R_[ob[0]] > others.max() * 1.1 if c.relation == "larger" else R_[ob[0]] < others.min() * 0.9
    if c.kind == "placed":
        b = houses.room_box[h, houses.obj_room[h, ob[0]]]
        x, y = P[ob[0]]
        gx, gy = min(x - b[0], b[2] - x) - R_[ob[0]], min(y - b[1], b[3] - y) - R_[ob[0]]
        return {"corner": gx <= 0.51 and gy <= 0.51, "wall": min(gx, gy) <= 0.13,
                "middle": np.hypot(x - (b[0] + b[2]) / 2, y - (b[1] + b[3]) / 2) <= 0.16 * min(b[2] - b[0], b[3] - b[1])}[c.relation]
    if c.kind == "distance":
        length = float(np.linalg.norm(np.diff(xy[c.node: c.edge + 1], axis=0), axis=1).sum())
        per = {"meters": 1.0, "metres": 1.0, "steps": 0.75, "paces": 0.75, "feet": 0.3048, "yards": 0.9144}[c.relation]
        return abs(c.count * per - length) <= 0.35 * length + 1.6
    raise AssertionError(f"unknown claim kind {c.kind!r}")


def test_every_relation_is_true(spoken, tiny):
    houses = tiny.houses
    kinds = {}
    for ep, texts, infos in spoken:
        for i, (row, inf) in enumerate(zip(texts, infos)):
            h, _, xy = _path(houses, ep, i)
            for text, info in zip(row, inf):
                for c in info.claims:
                    assert not c.noisy
                    assert check_claim(c, houses, h, xy, float(ep.heading[i])), f"{c} is false: {text}"
                    kinds[c.kind] = kinds.get(c.kind, 0) + 1
    for k in ("past", "side_turn", "at_goal", "towards", "between", "goal_door"):
        assert kinds.get(k, 0) >= 10, kinds
    assert len(kinds) >= 15, kinds


def test_appearance_v2_rooms_are_described_as_rendered():
    """With appearance v2 houses the walls and floors said are the rendered ones, and nothing invented about them."""
    if "appearance" not in {f.name for f in dataclasses.fields(dataset.DatasetConfig)}:
        pytest.skip("no appearance v2 in this tree (the appearance commit adds DatasetConfig.appearance)")
    ds = _build("tiny", appearance="v2")
    looks = 0
    for ep in ds.splits.values():
        texts, infos = speaker.generate_instructions(ds.houses, ep, dataclasses.replace(V2, words_mean=40.0),
                                                     return_info=True)
        for i, (row, inf) in enumerate(zip(texts, infos)):
            h, _, xy = _path(ds.houses, ep, i)
            for text, info in zip(row, inf):
                for c in info.claims:
                    assert check_claim(c, ds.houses, h, xy, float(ep.heading[i])), f"{c} is false: {text}"
                    looks += c.kind == "room_look"
                invented = [f for f in L.ROOM_FEATURES if f not in L.ROOM_FEATURES_CEILING and f in text.lower()]
                assert not invented, text
    assert looks >= 5


def test_left_and_right_words_follow_the_claims(spoken):
    """Each left / right word of an instruction is backed by a side claim (a turn, a landmark's or a door's side)."""
    for _, texts, infos in spoken:
        for row, inf in zip(texts, infos):
            for text, info in zip(row, inf):
                said = len(re.findall(r"\b(left|right)\b", text.lower()))
                sides = sum(1 for c in info.claims if c.side != 0 or c.relation in ("left", "right"))
                assert said <= sides, text


def test_noise_flips_sides_and_names_absent_classes(tiny):
    ep = tiny.splits["train"]
    houses = tiny.houses
    noisy = dataclasses.replace(V2, noise_side=0.3, noise_landmark=0.3)
    clean = speaker.generate_instructions(houses, ep, V2)
    texts, infos = speaker.generate_instructions(houses, ep, noisy, return_info=True)
    assert texts != clean
    n_noisy = n_side = 0
    for i, row in enumerate(infos):
        h, _, xy = _path(houses, ep, i)
        for info in row:
            for c in info.claims:
                n_noisy += c.noisy
                side_claim = c.kind in ("side_turn", "door_past", "door") or (c.kind == "past" and c.side)
                if c.noisy and side_claim and not c.objects:
                    assert not check_claim(c, houses, h, xy, float(ep.heading[i]))  # the flip is wrong
                    n_side += 1
                elif not c.noisy:
                    assert check_claim(c, houses, h, xy, float(ep.heading[i]))
    assert n_noisy > 20 and n_side > 5


# ----------------------------------------------------------------------------- lexicon


def test_lexicon_tables_are_consistent():
    colour = set(L.COLOUR_OF_WORD)
    size = {w for v in list(L.OBJECT_SIZE.values()) + list(L.ROOM_SIZE.values()) for w in v} | {"tall", "short", "long"}
    ungrounded = ([m for v in O.MATERIALS.values() for m in v] + list(O.STYLES) + list(O.SUBJECTS) + list(L.ADJ_NICE)
                  + [d for v in O.DETAILS.values() for d in v] + [f for v in L.FLOORING.values() for f in v]
                  + list(L.ROOM_FEATURES) + [k for k, _ in L.DOOR_KINDS])
    for p in ungrounded:
        t = set(_words(p))
        assert not t & colour, p  # colours are grounded: never in a word the house does not back
        assert not t & size, p  # so are sizes
    idx, longest = _phrase_index()
    for c, details in O.DETAILS.items():  # a detail names no other object class
        for p in details:
            assert all(v == C.OBJECT_INDEX[c] for (k, v), _ in _mentions(p, idx, longest) if k == "obj"), (c, p)
    words = [p for name in ("MOVE", "ENTER", "EXIT", "PASS", "CROSS", "FOLLOW", "TOWARD", "STOP", "STOP_TAIL", "DONE",
                            "ARRIVE", "SEE", "THERE_IS", "DIRECTLY", "NOW", "FINALLY", "OPENERS", "THEN", "MANNER", "HEDGE",
                            "FEW", "SHORT", "LONG", "NEAR", "FRONT", "AROUND", "DOOR_WORDS", "ROOM_FEATURES")
             for p in getattr(L, name)]
    for p in list(O.SUBJECTS) + list(O.STYLES) + [m for v in O.MATERIALS.values() for m in v] + words:
        assert not [k for (k, _), _ in _mentions(p, idx, longest) if k in ("obj", "room")], p  # names nothing
    for p in L.all_phrases() + O.object_phrases():  # "right" / "left" only ever as a side
        w = _words(p)
        assert ("right" not in w or p in L.SIDE_WORDS["right"]) and ("left" not in w or p in L.SIDE_WORDS["left"]), p
    assert L.ing("stop") == "stopping" and L.ing("make your way") == "making your way" and L.ing("enter") == "entering"
    assert L.participle("go through") == "gone through" and L.participle("cross") == "crossed"
    assert L.plural("chest of drawers") == "chests of drawers" and L.plural("bench") == "benches"
    assert L.article("armchair") == "an" and L.article("unit") == "a"


# ----------------------------------------------------------------------------- configs


def test_speaker_is_a_dataset_config_field_in_the_cache_key_and_a_training_override():
    from vlnjax.train import configs as tc
    from vlnjax.train import train as tr

    assert dataset.get_config("r2r").speaker.version == "v2" and dataset.get_config("small").speaker.version == "v2"
    assert dataset.get_config("tiny").speaker.version == "v1"
    r2r = dataset.get_config("r2r")
    v1 = dataset.with_speaker(r2r, "v1")
    assert v1.speaker.version == "v1" and v1.key() != r2r.key()
    noisy = dataset.with_speaker(r2r, noise=0.1)
    assert noisy.speaker.noise_side == noisy.speaker.noise_landmark == 0.1 and noisy.key() != r2r.key()
    assert dataset.with_speaker(r2r).key() == r2r.key()
    with pytest.raises(ValueError, match="needs the v2 speaker"):
        dataset.with_speaker(dataset.get_config("tiny"), noise=0.1)
    cfg = tc.get_config("smna_tiny", ["speaker=v2", "speaker_noise=0.2"])
    assert (cfg.speaker, cfg.speaker_noise) == ("v2", 0.2)
    tr.check_config(cfg)
    with pytest.raises(tc.ConfigError, match="speaker"):
        tc.get_config("smna_tiny", ["speaker=v3"])
    with pytest.raises(tc.ConfigError, match="speaker_noise"):
        tc.get_config("smna_tiny", ["speaker=v2", "speaker_noise=1.5"])
    with pytest.raises(tc.ConfigError, match="needs the v2 speaker"):
        tr.check_config(tc.get_config("smna_tiny", ["speaker_noise=0.2"]))  # tiny speaks v1
    with pytest.raises(tc.ConfigError, match="real R2R mode"):
        tc.get_config("smna_tiny", ["r2r_connectivity=x", "r2r_tasks=R2R_train.json", "speaker=v1"])
