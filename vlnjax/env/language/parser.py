"""Rule-based instruction parser (tier 1, DESIGN 6): English text -> ordered sub-goals -> fixed-size slot arrays.

Host-side Python. ``parse(text)`` returns a ``Parse``: an ordered tuple of ``SubGoal`` (action, direction, landmark
colour + object class, room category, ordinal, the clause it came from, the head noun of an open-class landmark) whose
last element is always the stop clause's sub-goal, plus the words outside the parser's lexicon (reported, never dropped
silently). ``to_slots`` packs many parses into padded ``[N, G]`` int32 arrays for jit.

How text becomes sub-goals:

1. Tokens (lower case; hyphens and slashes split; line breaks and a capitalised verb after a lower-case word end a
   sentence; typos one edit from a landmark / room / door / motion word and words run together are mended:
   "kitchn", "livingroom"); multi-word names are matched longest first against the lexicon (rooms, objects, colours,
   ordinals, door words, open-class landmark heads): the template speaker's tables (``speaker.ROOM_WORDS`` ...),
   synonyms of real R2R text (lounge / family room / den, couch / loveseat, island -> counter, en suite -> bathroom,
   ...) and the v2 grammar speaker's own tables (``parsing.speaker_words``: its room names, object kinds such as
   "sleeper sofa" / "book rack" / "bar stool", colour shades, attributes, and the details it says after a noun,
   "with a vase on it", "of a lighthouse", which name no landmark of the route); "steps" after up / down or an
   ordinal are the stairs. Before chunking, ``parsing.rewrite`` turns multi-word expressions into canonical tokens
   ("come to a stop" / "hold your position" -> stop, "your destination is next to" -> stop next to, "rotate
   clockwise" -> turn right, "do a u turn" -> turn around, "you will notice" -> there is) and drops what is no step
   ("You are standing next to the sofa.", "If you reach the piano, you have gone too far.").
2. Clauses: sentences are cut at ``. ! ? ;``, then at commas, "then", "and" / "but" / "to" before a verb, "after
   that", and before a clause verb right after a finished phrase (run-on sentences: "turn right walk towards the
   window"). A clause without a verb ("At the red chair, turn left", "..., past the sofa on your left") joins the next
   clause when it opens with a preposition, else the previous one (and the previous one when it ends its sentence:
   "walk straight, past the bed. Stop by the dresser."). "The dining room has four chairs" makes no sub-goal.
3. A clause with a stop word (stop / wait / halt / stand ...) is a stop clause: its first landmark, first room, first
   ordinal and first side ("on your left") after the stop word fill the stop sub-goal (those before it when nothing
   follows: "at the red chair, stop"; landmarks before it then are steps of their own: "past the sofa, stop by the
   chair"). Consecutive stop clauses merge; an earlier stop
   clause followed by more movement becomes a ``go`` to its target; text without any stop clause ends with a bare
   stop sub-goal (stop after the last sub-goal). A clause that describes where you will be ("the room you enter will
   be a living room", "you will be in the kitchen") makes no sub-goal: its room goes to the stop.
4. Any other clause is read left to right: a turn phrase ("turn left", "bear right" = slight, "make a left", "take the
   second right", "turn around", "go left") makes a ``turn`` sub-goal; every noun phrase makes one sub-goal whose action
   comes from the preposition or verb before it -- into / enter / to a room: ``enter``; through / down / along /
   across a room: ``go``; past / passed / by / with / between / around: ``pass``; out of / exit / leave: ``exit``; to /
   towards / until you reach a landmark: ``go``; up / down the stairs: ``go`` with direction up / down. "at X" gives X
   to the clause's turn (and says where the previous sub-goal is when there is no turn); "in ROOM" qualifies the
   previous sub-goal; a door phrase is an ``enter`` after into / enter / take ("take the second door on the left"),
   an ``exit`` after exit verbs and a ``go`` after through / to / towards (a door is not a room), and it takes the room
   of a following "into / to / of ROOM" as one ``enter``; "on your left" gives its side to the previous sub-goal;
   "straight / forward / ahead" gives ``straight`` to the clause's first movement sub-goal (a bare "walk forward" is
   ``go straight``).

A noun phrase's head is the last noun of its run of modifiers ("the bar stools" -> chair, "the china cabinet" ->
cabinet, "the kitchen counter" -> counter in the kitchen). A head outside the 21 object classes is an open-class
landmark (a known landmark head such as fireplace / pillar / window, or any unknown noun after a determiner): it keeps
its head noun in ``SubGoal.landmark`` and has ``obj == OPEN_OBJECT`` (-2), which no detector matches. Parts and
surfaces are not landmarks ("the foot of the bed" -> bed; "the wooden floor").

The conventions are the ones the hand-labelled sets in ``tests/data/`` are written in (``parser_annotator_heldout.txt``
lists them); ``python -m experiments.parser_eval`` scores the parser on them.

This module is the parser's public face; the stages live in ``vlnjax.env.language.parsing`` (``subgoals``, ``lexicon``,
``speaker_words``, ``normalise``, ``rewrite``, ``chunker``, ``fill``, ``arrays``, ``gold``).
"""

from vlnjax.env.language.parsing.arrays import ParseStats, Slots, parse_stats, to_slots
from vlnjax.env.language.parsing.fill import parse
from vlnjax.env.language.parsing.gold import GOLD_FIELDS, SLOT_NAMES, gold_markdown, read_gold, score_gold
from vlnjax.env.language.parsing.lexicon import (COLOUR_FORMS, DOOR_WORDS, GENERIC_ROOM_WORDS, OBJECT_FORMS, OPEN_HEADS,
                                                 ORDINALS, ROOM_FORMS, STOP_WORDS, lexicon)
from vlnjax.env.language.parsing.subgoals import (ACTION_INDEX, ACTIONS, DIRECTION_INDEX, DIRECTIONS, MAX_SUBGOALS,
                                                  OPEN_OBJECT, STOP_ACTION, Parse, SubGoal)

__all__ = ["ACTIONS", "ACTION_INDEX", "COLOUR_FORMS", "DIRECTIONS", "DIRECTION_INDEX", "DOOR_WORDS", "GOLD_FIELDS",
           "GENERIC_ROOM_WORDS", "MAX_SUBGOALS", "OBJECT_FORMS", "OPEN_HEADS", "OPEN_OBJECT", "ORDINALS", "ParseStats", "Parse", "ROOM_FORMS",
           "SLOT_NAMES", "STOP_ACTION", "STOP_WORDS", "Slots", "SubGoal", "gold_markdown", "lexicon", "parse",
           "parse_stats", "read_gold", "score_gold", "to_slots"]
