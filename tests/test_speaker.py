"""Template speaker: determinism, variety, length, truthfulness of landmarks / rooms / turns."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from conftest import make_graph_houses

from vlnjax.env import constants as C
from vlnjax.env.language import parser, speaker
from vlnjax.env.world import dataset
from vlnjax.env.world.types import Episodes

CFG = speaker.SpeakerConfig()


def build_tiny():
    """The tiny benchmark without the optional extras (features / stored language) the speaker does not need."""
    fields = {f.name for f in dataclasses.fields(dataset.DatasetConfig)}
    return dataset.build(dataset.get_config("tiny", **{k: False for k in ("with_features", "with_language") if k in fields}))


@pytest.fixture(scope="module")
def tiny():
    return build_tiny()


@pytest.fixture(scope="module")
def spoken(tiny):
    """(split name, episodes, instructions, infos) for every split of tiny."""
    out = []
    for name, ep in tiny.splits.items():
        texts, infos = speaker.generate_instructions(tiny.houses, ep, CFG, return_info=True)
        out.append((name, ep, texts, infos))
    return out


def _polyline_distance(pts: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Distance from points pts [M, 2] to the polyline xy [L, 2]."""
    if len(xy) == 1:
        return np.linalg.norm(pts - xy[0], axis=-1)
    a, b = xy[:-1][None], xy[1:][None]
    d = b - a
    t = np.clip(((pts[:, None] - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-12), 0, 1)
    proj = a + t[..., None] * d
    return np.linalg.norm(pts[:, None] - proj, axis=-1).min(1)


def _path_xy(houses, ep, i):
    h = int(ep.house[i])
    nodes = ep.path[i, : ep.path_len[i]]
    return h, nodes, np.asarray(houses.vp_pos[h])[nodes, :2]


def _rooms_on_path(houses, h, nodes):
    """Viewpoint rooms of the path plus both rooms of every doorway viewpoint on it (independent of the speaker)."""
    rooms = {int(houses.vp_room[h, v]) for v in nodes}
    dm = houses.door_mask[h]
    dpos, drooms = houses.door_pos[h][dm], houses.door_rooms[h][dm]
    for v in nodes:
        d = np.linalg.norm(dpos - houses.vp_pos[h, v, :2], axis=-1)
        if len(d) and d.min() < 0.05:
            rooms.update(int(r) for r in drooms[d.argmin()])
    return rooms


def test_deterministic_and_seeded(tiny):
    ep = tiny.splits["val_seen"]
    a = speaker.generate_instructions(tiny.houses, ep, CFG)
    b = speaker.generate_instructions(tiny.houses, ep, CFG)
    assert a == b
    c = speaker.generate_instructions(tiny.houses, ep, dataclasses.replace(CFG, seed=1))
    assert a != c
    # an episode's instructions do not depend on which other episodes are spoken with it
    sub = ep.index(np.array([3, 1]))
    assert speaker.generate_instructions(tiny.houses, sub, CFG) == [a[3], a[1]]


def test_three_distinct_instructions_within_length_bounds(spoken):
    words = []
    for _, ep, texts, infos in spoken:
        assert len(texts) == ep.size
        for row, inf in zip(texts, infos):
            assert len(row) == 3 and len(set(row)) == 3, row
            for t, i in zip(row, inf):
                n = speaker.word_count(t)
                assert i.words == n
                assert CFG.min_words <= n <= CFG.max_words, t
                assert t[0].isupper() and t.endswith(".")
                words.append(n)
    assert 24.0 <= np.mean(words) <= 34.0, np.mean(words)


def _landmarks(text):
    return [(g.obj, g.colour) for g in parser.parse(text).subgoals if g.obj >= 0]


def _rooms(text):
    return [g.room for g in parser.parse(text).subgoals if g.room >= 0]


def test_every_landmark_exists_near_the_path(spoken, tiny):
    houses = tiny.houses
    checked = 0
    for _, ep, texts, infos in spoken:
        for i, (row, inf) in enumerate(zip(texts, infos)):
            h, nodes, xy = _path_xy(houses, ep, i)
            om = houses.obj_mask[h]
            gap = _polyline_distance(houses.obj_pos[h][om], xy) - houses.obj_radius[h][om]
            cls, col = houses.obj_class[h][om], houses.obj_colour[h][om]
            for t, info in zip(row, inf):
                # judged by the tier-1 parser (vlnjax.env.language.parser), an implementation independent of the
                # speaker's templates
                for c, colour in _landmarks(t):
                    ok = (cls == c) & ((col == colour) if colour >= 0 else True) & (gap <= 2.5)
                    assert ok.any(), f"{C.OBJECT_CLASSES[c]} ({colour}) not near the path: {t}"
                    checked += 1
                # the speaker's own record agrees: each object index it used is near the path too
                for o in info.landmarks:
                    j = int(np.nonzero(np.nonzero(om)[0] == o)[0][0])
                    assert gap[j] <= 2.5
    assert checked > 100


def test_every_room_named_is_on_the_path(spoken, tiny):
    houses = tiny.houses
    named = 0
    for _, ep, texts, _ in spoken:
        for i, row in enumerate(texts):
            h, nodes, _ = _path_xy(houses, ep, i)
            types = {int(houses.room_type[h, r]) for r in _rooms_on_path(houses, h, nodes)}
            for t in row:
                for r in _rooms(t):
                    assert r in types, f"{C.ROOM_TYPES[r]} is not on the path: {t}"
                    named += 1
    assert named > 100


def test_final_clause_goal_room_flag_matches_text(spoken, tiny):
    houses = tiny.houses
    shares = []
    for _, ep, texts, infos in spoken:
        ann = speaker.annotate(texts, houses, ep)
        for i, (row, inf) in enumerate(zip(texts, infos)):
            gtype = int(houses.room_type[ep.house[i], houses.vp_room[ep.house[i], ep.goal[i]]])
            for k, (t, info) in enumerate(zip(row, inf)):
                p = speaker.parse(t)
                assert p.tokens[p.final_start] in speaker.STOP_WORDS
                assert parser.parse(t).stop.action == "stop"  # the independent parser finds the stop clause too
                assert ann["final_names_goal_room"][i, k] == info.final_names_goal_room, t
                assert ann["names_room"][i, k] == info.names_room, t
                assert ann["names_landmark"][i, k] == info.names_landmark, t
                if info.final_names_goal_room:
                    assert gtype in p.final_rooms()
                shares.append(info.final_names_goal_room)
    assert 0.2 < np.mean(shares) < 0.9


def _hand_house(points, room="living room", objects=()):
    """One room covering every viewpoint; points joined in a chain; objects (x, y, class, colour)."""
    pts = np.array([[x, y, 1.5] for x, y in points], np.float32)
    edges = np.array([[i, i + 1] for i in range(len(pts) - 1)])
    h = make_graph_houses([(pts, edges)])
    lo, hi = pts[:, :2].min(0) - 3, pts[:, :2].max(0) + 3
    n_obj = max(len(objects), 1)
    obj = np.array([[x, y] for x, y, _, _ in objects] or [[0, 0]], np.float32)
    return h.replace(
        room_box=np.array([[[lo[0], lo[1], hi[0], hi[1]]]], np.float32),
        room_type=np.array([[C.ROOM_INDEX[room]]], np.int32),
        room_mask=np.ones((1, 1), bool),
        vp_room=np.zeros((1, h.vp_room.shape[1]), np.int32),
        obj_pos=obj[None],
        obj_radius=np.full((1, n_obj), 0.3, np.float32),
        obj_z=np.tile(np.array([0.0, 1.0], np.float32), (1, n_obj, 1)),
        obj_class=np.array([[C.OBJECT_INDEX[c] for _, _, c, _ in objects] or [0]], np.int32),
        obj_colour=np.array([[C.COLOUR_INDEX[c] for _, _, _, c in objects] or [0]], np.int32),
        obj_room=np.zeros((1, n_obj), np.int32),
        obj_mask=np.array([[True] * len(objects) or [False]]),
    )


def _episodes(n_nodes, heading, count=12):
    path = np.tile(np.arange(n_nodes, dtype=np.int32), (count, 1))
    return Episodes(
        house=np.zeros(count, np.int32), start=np.zeros(count, np.int32),
        goal=np.full(count, n_nodes - 1, np.int32), path=path, path_len=np.full(count, n_nodes, np.int32),
        heading=np.full(count, heading, np.float32), distance=np.zeros(count, np.float32),
        path_id=np.arange(count, dtype=np.int32),
    )


LEFT = re.compile(r"\bleft\b")
RIGHT = re.compile(r"\bright\b")


@pytest.mark.parametrize("mirror", [False, True])
def test_turn_words_follow_the_geometry(mirror):
    # North 4 m, then east (or west, mirrored) 4 m: an L where the agent must turn right (left).
    sx = -1.0 if mirror else 1.0
    pts = [(0, 0), (0, 2), (0, 4), (2 * sx, 4), (4 * sx, 4)]
    houses = _hand_house(pts)
    cfg = dataclasses.replace(CFG, min_words=3, difficulty=1.0)
    texts = speaker.generate_instructions(houses, _episodes(len(pts), 0.0), cfg)
    want, other = (LEFT, RIGHT) if mirror else (RIGHT, LEFT)
    for row in texts:
        for t in row:
            assert want.search(t.lower()) and not other.search(t.lower()), t
    # Starting with the back to the path (heading pi), the first thing to do is to turn around.
    texts = speaker.generate_instructions(houses, _episodes(len(pts), np.pi), cfg)
    for row in texts:
        for t in row:
            assert re.search(r"turn around|turn back|turn all the way around|u-turn", t.lower()), t
    # Starting facing east (pi/2) the first move (north) is a left turn.
    texts = speaker.generate_instructions(houses, _episodes(len(pts), np.pi / 2), cfg)
    for row in texts:
        for t in row:
            first = t.lower().split(".")[0]
            assert LEFT.search(first), t


def test_landmark_side_and_stop_landmark():
    # Straight walk north with a red sofa on the right (east) of the path and a blue lamp at the goal.
    pts = [(0, 0), (0, 2), (0, 4), (0, 6)]
    houses = _hand_house(pts, objects=[(1.0, 3.0, "sofa", "red"), (0.9, 6.4, "lamp", "blue")])
    cfg = dataclasses.replace(CFG, min_words=3, p_landmark=1.0)
    texts = speaker.generate_instructions(houses, _episodes(len(pts), 0.0, count=30), cfg)
    flat = [t.lower() for row in texts for t in row]
    assert any("blue lamp" in t for t in flat)
    for t in flat:
        assert "left" not in t, t  # both objects are to the right; there is no turn
        if "on your right" in t:
            assert re.search(r"((red )?(sofa|couch)|(blue )?lamp)[a-z ]* on your right", t), t


def test_unknown_rooms_and_no_objects_still_speak():
    # Real-scan style graph: no room labels, no objects -> turn-only instructions.
    pts = [(0, 0), (0, 2), (2, 2), (2, 4)]
    houses = make_graph_houses([(np.array([[x, y, 1.5] for x, y in pts]), np.array([[0, 1], [1, 2], [2, 3]]))])
    cfg = dataclasses.replace(CFG, min_words=3)
    texts, infos = speaker.generate_instructions(houses, _episodes(len(pts), 0.0, 4), cfg, return_info=True)
    for row, inf in zip(texts, infos):
        assert len(set(row)) == 3
        for t, i in zip(row, inf):
            assert not i.names_room and not i.landmarks
            assert RIGHT.search(t.lower()), t


def test_annotate_plain_text():
    p = speaker.parse("Exit the bedroom and walk down the hall past the red couch. Wait by the door of the bathroom.")
    assert [C.ROOM_TYPES[r] for r, _ in p.rooms] == ["bedroom", "hallway", "bathroom"]
    assert p.objects[0][:2] == (C.OBJECT_INDEX["sofa"], C.COLOUR_INDEX["red"])
    assert [C.ROOM_TYPES[r] for r in p.final_rooms()] == ["bathroom"]


def test_config_validation():
    with pytest.raises(ValueError, match="difficulty"):
        speaker.SpeakerConfig(difficulty=1.5)
    with pytest.raises(ValueError, match="min_words"):
        speaker.SpeakerConfig(min_words=50, max_words=40)
    easy, hard = speaker.SpeakerConfig(difficulty=0.0), speaker.SpeakerConfig(difficulty=1.0)
    assert easy.variety < hard.variety and easy.omit < hard.omit and easy.distract < hard.distract


# sha256 of json.dumps({split: instructions}, sort_keys=True) of the tiny benchmark's v1 instructions, taken before the
# speaker became a package (commit 81870eb): v1 must keep reproducing them.
V1_TINY_SHA256 = "2201932683a7b8a2830393f36efe4e6d5da6859df6be46a7180dd67890a3e522"


def test_v1_reproduces_the_earlier_instructions(tiny):
    import hashlib
    import json

    out = {s: speaker.generate_instructions(tiny.houses, ep, speaker.SpeakerConfig(version="v1"))
           for s, ep in tiny.splits.items()}
    assert hashlib.sha256(json.dumps(out, sort_keys=True).encode()).hexdigest() == V1_TINY_SHA256
