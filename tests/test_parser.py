"""Instruction parser (tier 1): the hand-written gold sets (template-like and real-annotator style), open-class
landmarks, the template speaker, properties, bad input, the scoring command."""

from __future__ import annotations

import dataclasses
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vlnjax.env import constants as C
from vlnjax.env.language import parser as P
from vlnjax.env.language import speaker
from vlnjax.env.world import dataset

GOLD = Path(__file__).parent / "data" / "parser_r2r_style.txt"
ANNOTATOR_DEV = Path(__file__).parent / "data" / "parser_annotator_dev.txt"
ANNOTATOR_HELDOUT = Path(__file__).parent / "data" / "parser_annotator_heldout.txt"


@pytest.fixture(scope="module")
def gold():
    return P.read_gold(GOLD)


def test_gold_set_size_and_format(gold):
    pairs = [p for v in gold.values() for p in v]
    sentences = sum(t.count(".") for t, _ in pairs)
    assert len(pairs) >= 100 and sentences >= 100
    assert set(gold) == {"dev", "held-out"}
    assert len({t for t, _ in pairs}) == len(pairs), "duplicate instructions in the gold set"


def test_gold_exact_match_and_slot_precision_recall(gold):
    scores = {name: P.score_gold(pairs) for name, pairs in gold.items()}
    print("\n" + P.gold_markdown(scores))  # the report (pytest -s shows it)
    for name, s in scores.items():
        for text, g, p in s["failures"]:
            print(f"[{name}] {text}\n   gold {g}\n   got  {p}")
        assert s["exact"] >= 0.9, name
        assert s["stop"] >= 0.95, name
        for slot in P.SLOT_NAMES:
            assert s["precision"][slot] >= 0.9 and s["recall"][slot] >= 0.9, (name, slot)


def test_score_gold_counts_errors():
    """The scorer itself: a wrong landmark costs obj precision and recall, a missing sub-goal costs recall."""
    gold = (("pass", "none", -1, C.OBJECT_INDEX["sofa"], -1, 0), ("stop", "none", -1, -1, C.ROOM_INDEX["kitchen"], 0))
    s = P.score_gold([("Walk past the chair. Stop in the kitchen.", gold)])
    assert s["exact"] == 0.0 and s["stop"] == 1.0
    assert s["precision"]["obj"] == 0.0 and s["recall"]["obj"] == 0.0
    assert s["recall"]["room"] == 1.0 and s["precision"]["action"] == 1.0
    s = P.score_gold([("Stop in the kitchen.", gold)])
    assert s["recall"]["action"] == 0.5 and s["precision"]["action"] == 1.0


@pytest.mark.parametrize("text, expected", [
    ("Walk out of the bedroom and turn left. Go down the hall and take the second door on the right. Wait by the sink.",
     [("exit", "none", -1, -1, "bedroom", 0), ("turn", "left", -1, -1, -1, 0), ("go", "none", -1, -1, "hallway", 0),
      ("enter", "right", -1, -1, -1, 2), ("stop", "none", -1, "sink", -1, 0)]),
    ("Go up the stairs into the lounge and wait by the red family room sofa.",
     [("go", "up", -1, -1, "stairs", 0), ("enter", "none", -1, -1, "living room", 0),
      ("stop", "none", "red", "sofa", "living room", 0)]),
    ("At the blue chair, turn slightly right.",
     [("turn", "slight right", "blue", "chair", -1, 0), ("stop", "none", -1, -1, -1, 0)]),
])
def test_hand_checked_parses(text, expected):
    def idx(v, table):
        return table[v] if isinstance(v, str) else v

    want = [(a, d, idx(c, C.COLOUR_INDEX), idx(o, C.OBJECT_INDEX), idx(r, C.ROOM_INDEX), n) for a, d, c, o, r, n in expected]
    assert [s.slots() for s in P.parse(text).subgoals] == want


def test_template_speaker_landmarks_and_rooms_recovered():
    """Every landmark (colour + class) and room the speaker says is in the parse, and nothing else."""
    ds = dataset.build(dataset.get_config("tiny", with_features=False, with_language=False))
    ep = ds.splits["val_unseen"]
    texts, infos = speaker.generate_instructions(ds.houses, ep, speaker.SpeakerConfig(), return_info=True)
    hs = ds.houses
    n = 0
    for i, (ts, ins) in enumerate(zip(texts, infos)):
        h = int(ep.house[i])
        for t, info in zip(ts, ins):
            p = P.parse(t)
            got = Counter((s.colour, s.obj) for s in p.subgoals if s.has_landmark)
            said = Counter((int(hs.obj_colour[h, o]) if c else -1, int(hs.obj_class[h, o]))
                           for o, c in zip(info.landmarks, info.coloured))
            assert got == said, t
            rooms = Counter(s.room for s in p.subgoals if s.room >= 0)
            assert rooms == Counter(int(hs.room_type[h, r]) for r in info.rooms), t
            assert p.unknown_words == (), (t, p.unknown_words)
            assert [s.action for s in p.subgoals].count("stop") == 1 and p.stop.action == "stop"
            n += 1
    assert n == 3 * ep.house.shape[0]


LEX = P.lexicon()


@settings(max_examples=150, deadline=None)
@given(colour=st.sampled_from(sorted(LEX["colour"])), obj=st.sampled_from(sorted(LEX["object"])),
       room=st.sampled_from(sorted(LEX["room"])),
       frame=st.sampled_from(["Walk past the {c} {o}.", "Turn left at the {c} {o}, then go forward.",
                              "Go towards the {c} {o} and turn right."]))
def test_every_landmark_word_is_found(colour, obj, room, frame):
    """Every colour / object / room form of the lexicon (speaker's and the parser's synonyms) parses to its index."""
    p = P.parse(frame.format(c=colour, o=obj) + f" Stop next to the {obj} in the {room}.")
    first = p.subgoals[0]
    assert (first.colour, first.obj) == (LEX["colour"][colour], LEX["object"][obj])
    assert (p.stop.obj, p.stop.room) == (LEX["object"][obj], LEX["room"][room])
    p = P.parse(f"Walk into the {room} and wait.")
    assert p.subgoals[0].action == "enter" and p.subgoals[0].room == LEX["room"][room]
    assert p.unknown_words == ()


CLAUSES = ["turn left", "walk down the hallway", "enter the kitchen", "exit the bedroom into the hall", "bear right",
           "walk past the red chair", "go up the stairs", "take the second door on the left", "turn around",
           "walk forward", "go through the lounge past the blue sofa"]
STOPS = ["stop next to the green plant", "wait by the door of the bathroom", "halt in the dining room", "stop",
         "wait there"]


@settings(max_examples=100, deadline=None)
@given(moves=st.lists(st.sampled_from(CLAUSES), min_size=0, max_size=6), stop=st.sampled_from(STOPS + [None]),
       joiners=st.lists(st.sampled_from([", then ", " and ", ". ", ", ", " and then "]), min_size=6, max_size=6))
def test_stop_clause_is_the_last_subgoal(moves, stop, joiners):
    parts = moves + ([stop] if stop else [])
    text = ""
    for k, c in enumerate(parts):
        text += (joiners[k - 1] if k else "") + c
    p = P.parse(text + ".")
    acts = [s.action for s in p.subgoals]
    assert acts[-1] == "stop" and acts.count("stop") == 1
    stop_sg = P.parse((stop or "") + ".").stop
    assert p.stop.slots() == stop_sg.slots()
    if not moves and not stop:
        assert p.empty


def test_bad_input_empty_unknown_and_type():
    p = P.parse("")
    assert p.empty and len(p.subgoals) == 1 and p.stop.action == "stop"
    p = P.parse("Sashay past the fireplace and loiter near the banister.")
    assert p.unknown_words == ("sashay", "loiter")  # the landmarks are read (open class), the verbs are not
    assert [s.landmark for s in p.subgoals] == ["fireplace", "banister", ""] and p.stop.action == "stop"
    assert P.parse("Saunter past the fireplace.").unknown_words == ()  # a verb of the v2 speaker's lexicon
    with pytest.raises(TypeError, match="str"):
        P.parse(None)
    with pytest.raises(ValueError, match="action"):
        P.SubGoal("fly", "none", -1, -1, -1, 0, "")
    with pytest.raises(ValueError, match="landmark"):
        P.SubGoal("go", "none", -1, P.OPEN_OBJECT, -1, 0, "")  # open class without its head noun
    with pytest.raises(ValueError, match="landmark"):
        P.SubGoal("go", "none", -1, C.OBJECT_INDEX["chair"], -1, 0, "", "chair")
    with pytest.raises(ValueError, match="obj"):
        P.SubGoal("go", "none", -1, -3, -1, 0, "")


def test_read_gold_rejects_malformed(tmp_path):
    f = tmp_path / "g.txt"
    f.write_text("Walk.\tgo q=1 ; stop\n")
    with pytest.raises(ValueError, match=r"g.txt:1: unknown slot 'q'"):
        P.read_gold(f)
    f.write_text("Walk.\tgo ; stop ; go\n")
    with pytest.raises(ValueError, match="last sub-goal"):
        P.read_gold(f)
    f.write_text("Walk. no tab\n")
    with pytest.raises(ValueError, match="g.txt:1"):
        P.read_gold(f)


def test_to_slots_shapes_padding_and_truncation(capsys):
    parses = [P.parse("Turn left and walk past the red chair. Stop in the kitchen."), P.parse(""),
              P.parse(". ".join(["Turn left", "turn right"] * 6) + ". Stop by the sofa.")]
    s = P.to_slots(parses, max_subgoals=5)
    out = capsys.readouterr().out
    assert "1 of 3 instructions had more than 5 sub-goals" in out
    assert s.action.shape == (3, 5) and s.action.dtype == np.int32 and s.mask.dtype == bool
    np.testing.assert_array_equal(s.num, [3, 1, 5])
    assert s.action[0].tolist() == [1, 4, 5, 5, 5] and s.mask[0].tolist() == [True, True, True, False, False]
    assert s.obj[0, 1] == C.OBJECT_INDEX["chair"] and s.colour[0, 1] == C.COLOUR_INDEX["red"]
    assert s.room[0, 2] == C.ROOM_INDEX["kitchen"] and s.room[0, 3] == -1
    assert s.action[2, 4] == P.STOP_ACTION and s.obj[2, 4] == C.OBJECT_INDEX["sofa"]  # the stop survives truncation
    stats = P.parse_stats(parses, max_subgoals=5)
    assert stats.empty == 1 and stats.over_max == 1
    with pytest.raises(ValueError, match="max_subgoals"):
        P.to_slots(parses, max_subgoals=0)


def test_subgoal_is_frozen():
    sg = P.parse("Stop.").stop
    with pytest.raises(dataclasses.FrozenInstanceError):
        sg.action = "go"


# ----------------------------------------------------------------------------- real-annotator language


def _labels(text):
    return [s.labels() for s in P.parse(text).subgoals]


O, R, K = C.OBJECT_INDEX, C.ROOM_INDEX, C.COLOUR_INDEX
OPEN = P.OPEN_OBJECT


@pytest.mark.parametrize("text, expected", [
    # an unknown noun after a determiner is an open-class landmark, kept as its (singular) head noun
    ("Walk past the two white pillars and stop.",
     [("pass", "none", K["white"], OPEN, -1, 0, "pillar"), ("stop", "none", -1, -1, -1, 0, "")]),
    ("walk passed the fireplace turn left and stop by the chandelier",  # "passed", a run-on, no full stop
     [("pass", "none", -1, OPEN, -1, 0, "fireplace"), ("turn", "left", -1, -1, -1, 0, ""),
      ("stop", "none", -1, OPEN, -1, 0, "chandelier")]),
    # unknown modifiers before a known head: the head decides
    ("Walk past the leather arm chair and the china cabinet. Stop.",
     [("pass", "none", -1, O["chair"], -1, 0, ""), ("pass", "none", -1, O["cabinet"], -1, 0, ""),
      ("stop", "none", -1, -1, -1, 0, "")]),
    # "go through the doorway" is not an enter; a door into a named room is one enter
    ("Go through the doorway and turn right. Walk through the door into the kitchen.",
     [("go", "none", -1, -1, -1, 0, ""), ("turn", "right", -1, -1, -1, 0, ""),
      ("enter", "none", -1, -1, R["kitchen"], 0, ""), ("stop", "none", -1, -1, -1, 0, "")]),
    # a description of the goal room is no move: its room goes to the stop
    ("Go through the door on the left, the room you enter will be a living room. Wait by the piano.",
     [("go", "left", -1, -1, -1, 0, ""), ("stop", "none", -1, O["piano"], R["living room"], 0, "")]),
    ("Leave the bedroom and enter the en suite, wait by the tub", [
        ("exit", "none", -1, -1, R["bedroom"], 0, ""), ("enter", "none", -1, -1, R["bathroom"], 0, ""),
        ("stop", "none", -1, O["bathtub"], -1, 0, "")]),
    # typos, words run together, steps of the stairs
    ("go down three steps into the livingroom and stop at the kitchn counter",
     [("go", "down", -1, -1, R["stairs"], 0, ""), ("enter", "none", -1, -1, R["living room"], 0, ""),
      ("stop", "none", -1, O["counter"], R["kitchen"], 0, "")]),
    ("Go up the stiars Turn left and stop on the third step", [
        ("go", "up", -1, -1, R["stairs"], 0, ""), ("turn", "left", -1, -1, -1, 0, ""),
        ("stop", "none", -1, -1, R["stairs"], 3, "")]),
    # parts and surfaces are not landmarks
    ("Stop at the foot of the bed on the wooden floor.", [("stop", "none", -1, O["bed"], -1, 0, "")]),
])
def test_annotator_phrasings(text, expected):
    assert _labels(text) == expected


def test_open_class_in_slot_arrays_and_stats():
    """The open-class id reaches the slot arrays (the head noun stays on the host); stats count open landmarks."""
    parses = [P.parse("Walk past the statue and stop by the red pillar in the kitchen."), P.parse("Stop.")]
    s = P.to_slots(parses, max_subgoals=4)
    assert s.obj[0].tolist() == [OPEN, OPEN, -1, -1] and s.colour[0, 1] == K["red"] and s.room[0, 1] == R["kitchen"]
    assert not parses[0].stop.has_landmark and parses[0].stop.open_landmark
    st = P.parse_stats(parses)
    assert st.open_landmarks == Counter({"statue": 1, "pillar": 1}) and st.open_stops == 1
    assert "2 open-class landmarks" in st.message()


def test_mend_typos_and_run_together_words():
    from vlnjax.env.language.parsing.normalise import mend, tokens

    assert mend("kitchn") == ("kitchen",) and mend("refridgerator") == ("refrigerator",)
    assert mend("livingroom") == ("living", "room") and mend("infront") == ("in", "front")
    assert mend("light") == ("light",) and mend("zzzzzz") == ("zzzzzz",)  # no substitution in short words
    assert tokens("past the sofa Turn left\nthen stop") == ["past", "the", "sofa", ".", "turn", "left", ".", "then",
                                                            "stop"]
    assert tokens("the butler\u2019s pantry") == ["the", "butler", "pantry"]


@pytest.fixture(scope="module")
def annotator():
    return {"dev": P.read_gold(ANNOTATOR_DEV)["all"], "heldout": P.read_gold(ANNOTATOR_HELDOUT)["all"]}


def test_annotator_sets_size_and_disjoint(annotator):
    assert len(annotator["heldout"]) >= 60 and len(annotator["dev"]) >= 60
    dev = {t.lower() for t, _ in annotator["dev"]}
    assert not dev & {t.lower() for t, _ in annotator["heldout"]}
    assert sum(any(g[3] == OPEN for g in gold) for _, gold in annotator["heldout"]) >= 20  # open class is tested


def test_annotator_scores(annotator):
    """The issue's targets on the held-out set (>= 40% exact sequences, every slot F1 >= 85) and the dev set."""
    for name, pairs in annotator.items():
        s = P.score_gold(pairs)
        print(f"\n[{name}]\n" + P.gold_markdown({name: s}))
        assert s["exact"] >= (0.9 if name == "dev" else 0.4), name
        for slot in P.SLOT_NAMES + ("stop_landmark",):
            assert s["f1"][slot] >= 0.85, (name, slot)


def test_read_gold_open_class(tmp_path):
    f = tmp_path / "g.txt"
    f.write_text("Walk past the urn.\tpass o=open:urn ; stop\n")
    assert P.read_gold(f)["all"][0][1][0] == ("pass", "none", -1, OPEN, -1, 0, "urn")
    f.write_text("Walk past the urn.\tpass o=open:Two_Urns ; stop\n")
    with pytest.raises(ValueError, match="g.txt:1: bad open-class head"):
        P.read_gold(f)
    f.write_text("Walk past the urn.\tpass o=urn ; stop\n")
    with pytest.raises(ValueError, match="bad value 'urn'"):
        P.read_gold(f)


def test_score_gold_open_class_heads_count_by_word():
    gold = (("pass", "none", -1, OPEN, -1, 0, "fireplace"), ("stop", "none", -1, OPEN, -1, 0, "statue"))
    s = P.score_gold([("Walk past the chandelier. Stop by the statue.", gold)])
    assert s["precision"]["obj"] == 0.5 and s["recall"]["obj"] == 0.5 and s["f1"]["stop_landmark"] == 1.0


def test_parser_eval_command(tmp_path, capsys):
    from experiments import parser_eval

    gold = tmp_path / "mine.txt"
    gold.write_text("Walk past the statue.\tpass o=open:statue ; stop\nTurn left.\tturn d=right ; stop\n")
    assert parser_eval.main(["--set", str(gold), "--failures"]) == 0
    out = capsys.readouterr().out
    assert "| mine.txt | 2 | 50.0 |" in out and "gold: `turn d=right ; stop`" in out
    tasks = tmp_path / "R2R_x.json"  # a made-up task file in the R2R format
    tasks.write_text('[{"path_id": 1, "instructions": ["Walk past the statue and stop.", "Turn left."]}]')
    assert parser_eval.main(["--r2r", str(tasks)]) == 0
    out = capsys.readouterr().out
    assert "| instructions | 2 |" in out and "statue 1" in out
    tasks.write_text('[{"path_id": 7, "instructions": "Walk."}]')
    assert parser_eval.main(["--r2r", str(tasks)]) == 2
    assert "entry 0 (path_id 7): field 'instructions'" in capsys.readouterr().err
    assert parser_eval.main(["--set", str(tmp_path / "none.txt")]) == 2


# ----------------------------------------------------------------------------- the v2 grammar speaker's language


def test_every_v2_speaker_name_parses_to_its_category():
    """Every noun phrase of the speaker's object tables (generic nouns and kinds, singular and plural), every room
    name and every colour shade parses to the category the speaker means by it (the parser reads those tables)."""
    from vlnjax.env.language.parsing.lexicon import _R2R_KEEP
    from vlnjax.env.language.speaker import lexicon as SL
    from vlnjax.env.language.speaker import objects as SO

    for phrase, i in SO.PHRASE_CLASS.items():
        for form in {phrase, SL.plural(phrase)} - _R2R_KEEP:
            assert P.parse(f"Walk past the {form}.").subgoals[0].obj == i, form
    for t in C.ROOM_TYPES:
        for name in SL.ROOM_NAMES[t] + tuple(k for k, _ in SL.ROOM_KINDS.get(t, ()) if k):
            if name != "room":
                text = "Walk outside." if name == "outside" else f"Walk into the {name}."
                assert P.parse(text).subgoals[0].room == C.ROOM_INDEX[t], name
    for c, names in SL.COLOUR_NAMES.items():
        for name in names:
            assert P.parse(f"Stop by the {name} chair.").stop.slots()[2:4] == (C.COLOUR_INDEX[c], O["chair"]), name


@pytest.mark.parametrize("text, expected", [
    # stop verbs of several words, the goal described instead of a stop, an opener that says where you start
    ("You are standing next to the piano. Rotate clockwise and hold your position next to the chair seat.",
     [("turn", "right", -1, -1, -1, 0, ""), ("stop", "none", -1, O["chair"], -1, 0, "")]),
    ("Proceed inside the sitting room. Come to rest there in the lounge.",
     [("enter", "none", -1, -1, R["living room"], 0, ""), ("stop", "none", -1, -1, R["living room"], 0, "")]),
    ("Lean left down the corridor space. Your destination is between the navy sleeper sofa and the book rack.",
     [("turn", "slight left", -1, -1, -1, 0, ""), ("go", "none", -1, -1, R["hallway"], 0, ""),
      ("stop", "none", K["blue"], O["sofa"], -1, 0, "")]),
    # details and a painting's subject name nothing on the route; a door passed is not a room entered
    ("Walk past the table with a vase on it and the painting of a tiger, past the door to the kitchen on your left. "
     "Freeze in the vicinity of the bar stools.",
     [("pass", "none", -1, O["table"], -1, 0, ""), ("pass", "none", -1, O["painting"], -1, 0, ""),
      ("pass", "left", -1, -1, -1, 0, ""), ("stop", "none", -1, O["chair"], -1, 0, "")]),
    # a fragment ending its sentence belongs to that sentence; asides about a room and "too far" are no step
    ("Proceed directly, past the green bed in the centre of the room. The bedroom has two lamps. Stop by the "
     "storage piece. If you reach the dresser, you have gone too far.",
     [("pass", "straight", K["green"], O["bed"], -1, 0, ""), ("stop", "none", -1, O["cabinet"], -1, 0, "")]),
    # the speaker's words are not mended as typos ("cease" is no "case"); a landmark passed before the stop verb
    ("Go into the meal area, past the kitchen sink and finally cease walking at the doorway to the washroom.",
     [("enter", "none", -1, -1, R["dining room"], 0, ""), ("pass", "none", -1, O["sink"], -1, 0, ""),
      ("stop", "none", -1, -1, R["bathroom"], 0, "")]),
])
def test_v2_speaker_phrasings(text, expected):
    assert _labels(text) == expected


@pytest.fixture(scope="module")
def v2_tiny():
    """The v2 speaker's instructions for the tiny train paths, with what it claims about each (its own record)."""
    cfg = dataclasses.replace(dataset.with_speaker(dataset.get_config("tiny"), "v2"), with_features=False,
                              with_language=False)
    ds = dataset.build(cfg, cache=False)
    ep = ds.split("train")
    texts, infos = speaker.generate_instructions(ds.houses, ep, cfg.speaker, return_info=True)
    return ds.houses, ep, texts, infos


def test_v2_stop_targets_match_the_speakers_claims(v2_tiny):
    """The parsed stop names the class of the object the speaker put at the goal ("at_goal" claims), or the room of
    the goal doorway ("goal_door"), for every instruction that has one (measured: 78 / 78 and 19 / 19)."""
    houses, ep, texts, infos = v2_tiny
    ocls, rtype = np.asarray(houses.obj_class), np.asarray(houses.room_type)
    hits = Counter()
    for i, (row, irow) in enumerate(zip(texts, infos)):
        h = int(ep.house[i])
        for text, info in zip(row, irow):
            stop = P.parse(text).stop
            at_goal = [c for c in info.claims if c.kind == "at_goal"]
            door = [c for c in info.claims if c.kind == "goal_door"]
            if at_goal:
                hits["at_goal"] += 1
                hits["at_goal ok"] += stop.obj in {int(ocls[h, o]) for o in at_goal[0].objects}
            elif door:
                hits["door"] += 1
                hits["door ok"] += stop.room == int(rtype[h, door[0].room])
    assert hits["at_goal"] >= 50 and hits["door"] >= 10
    assert hits["at_goal ok"] >= 0.95 * hits["at_goal"] and hits["door ok"] >= 0.95 * hits["door"], hits
