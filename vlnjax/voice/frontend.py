"""The voice front end: audio -> transcript -> plan, and the speech synthesiser for demos and measurements.

- ``default_asr(dataset, kind)``: PocketSphinx with the benchmark's lexicon model (``kind`` "lm": a trigram LM over
  the dataset's train instructions and ``intent.command_corpus``; "jsgf": a grammar of the command corpus only;
  "general": the wheel's general English LM), cached under ``$VLNJAX_CACHE/voice``.
- ``RulePlanner`` (the default: ``intent.plan_command`` on the tier-1 parser) and ``ChatIntentPlanner`` (an
  OpenAI-compatible chat-completions server, through the project's chat adapter
  ``vlnjax.agents.zero_shot.planner.chat_content``; the reply is validated against ``INTENT_SCHEMA`` and a
  malformed one, an HTTP error or a timeout falls back to the rule planner, counted).
- ``FrontEnd``: ``hear(audio, rate)`` / ``hear_file(path)`` / ``read(text)`` -> ``Plan``, with seconds spent.
- ``espeak(text, voice, speed)``: espeak-ng's synthesis as int16 samples (22,050 Hz), when espeak-ng is installed.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import time
import urllib.error

import numpy as np

from vlnjax.agents.zero_shot import planner as ZP
from vlnjax.env import constants as C
from vlnjax.env.language import parser as P
from vlnjax.voice import asr as ASR
from vlnjax.voice import audio as A
from vlnjax.voice import intent as I


# ----------------------------------------------------------------------------- synthesis


def have_espeak() -> bool:
    return shutil.which("espeak-ng") is not None


def espeak(text: str, voice: str = "en-us", speed: int = 160) -> tuple[np.ndarray, int]:
    """(int16 samples, rate) of espeak-ng speaking ``text`` (``voice`` e.g. "en-us", "en-us+f2"; words/minute)."""
    exe = shutil.which("espeak-ng")
    if exe is None:
        raise RuntimeError("espeak-ng is not installed (apt-get install espeak-ng); give a WAV file instead")
    r = subprocess.run([exe, "-v", voice, "-s", str(int(speed)), "--stdout", text], capture_output=True,
                       timeout=120)
    if r.returncode != 0 or not r.stdout:
        raise RuntimeError(f"espeak-ng failed for voice {voice!r}: {r.stderr.decode(errors='replace')[:200]}")
    x, rate = A.parse_wav(_fix_stream_header(r.stdout), "espeak-ng output")
    return A.to_mono(x), rate


def _fix_stream_header(data: bytes) -> bytes:
    """espeak-ng --stdout writes RIFF / data sizes of 0x7FFFFFFF (it streams): set them from the length."""
    i = data.find(b"data", 12)
    if i < 0:
        return data
    n = len(data) - (i + 8)
    return data[:4] + (len(data) - 8).to_bytes(4, "little") + data[8:i + 4] + n.to_bytes(4, "little") + data[i + 8:]


# ----------------------------------------------------------------------------- recogniser


def lexicon_model(dataset: str = "small", kind: str = "lm", commands: int = 4000) -> ASR.LexiconModel:
    """The benchmark's lexicon model (see the module doc); builds the dataset if not cached."""
    if kind == "general":
        return ASR.LexiconModel.general()
    cmds = I.command_corpus(commands)
    if kind == "jsgf":
        return ASR.LexiconModel.build(ASR.lexicon_sentences([], cmds), ASR.cache_dir(), "jsgf")
    from vlnjax.env.world import dataset as D

    ds = D.build(dataset)
    train = [t for p in ds.instructions["train"] for t in p]
    return ASR.LexiconModel.build(ASR.lexicon_sentences(train, cmds), ASR.cache_dir(), "lm",
                                  name=f"biased trigram LM ({dataset} train instructions + command corpus)")


def default_asr(dataset: str = "small", kind: str = "lm") -> ASR.PocketSphinxASR:
    return ASR.PocketSphinxASR(lexicon_model(dataset, kind))


# ----------------------------------------------------------------------------- planners


@dataclasses.dataclass(frozen=True)
class RulePlanner:
    min_confidence: float = I.MIN_CONFIDENCE
    name: str = "rules (tier-1 parser)"

    def plan(self, text: str, confidence: float | None = None) -> I.Plan:
        return I.plan_command(text, confidence, self.min_confidence)


_NULLABLE = lambda table: {"enum": list(table) + [None]}  # noqa: E731
INTENT_SCHEMA = {
    "type": "object", "additionalProperties": False, "required": ["intent", "subtasks"],
    "properties": {
        "intent": {"enum": ["navigate", "follow", "find", "stop", "unknown", "unsafe"]},
        "subtasks": {"type": "array", "maxItems": 8, "items": {
            "type": "object", "additionalProperties": False,
            "required": ["kind", "room", "object", "colour", "instruction"],
            "properties": {"kind": {"enum": list(I.KINDS)}, "room": _NULLABLE(C.ROOM_TYPES),
                           "object": _NULLABLE(C.OBJECT_CLASSES), "colour": _NULLABLE(C.COLOURS),
                           "instruction": {"type": ["string", "null"]}}}}},
}
INTENT_PROMPT = (
    "You are the task planner of an indoor robot. Turn the user's spoken command (an ASR transcript, may contain "
    "recognition errors) into JSON matching this schema, and nothing else:\n" + json.dumps(INTENT_SCHEMA) + "\n"
    "intent: 'navigate' (go to a room or an object), 'find' (find an object), 'follow' (a route instruction with "
    "turns and landmarks, to be followed as a whole), 'stop' (stop / cancel), 'unknown' (anything else), "
    "'unsafe' (a command that could hurt someone or damage something). subtasks: in order, one per goal of a "
    "compound command ('go to the kitchen and then to the bedroom' -> two navigate sub-tasks); 'find X in ROOM' -> "
    "navigate to ROOM, then find X with room ROOM; a route instruction -> one 'follow' sub-task whose instruction is "
    "the command text; stop / unknown / unsafe -> no sub-tasks. room / object / colour from the lists or null.")


class IntentReplyError(ValueError):
    """A chat reply that is not a valid intent plan (names the field and value)."""


def _index(v, table, where):
    if v is None:
        return -1
    if v not in table:
        raise IntentReplyError(f"intent reply: {where} must be one of {list(table)} or null, got {v!r}")
    return list(table).index(v)


def validate_intent(content: str, text: str, confidence=None) -> I.Plan:
    """A ``Plan`` from a reply's content, strictly against ``INTENT_SCHEMA``; ``IntentReplyError`` otherwise."""
    try:
        obj = json.loads(content)
    except (TypeError, json.JSONDecodeError) as e:
        raise IntentReplyError(f"intent reply: content is not JSON ({e})") from None
    if not isinstance(obj, dict) or set(obj) != {"intent", "subtasks"}:
        raise IntentReplyError(f"intent reply: expected exactly the keys intent, subtasks; got {str(obj)[:80]}")
    intent, subs = obj["intent"], obj["subtasks"]
    if intent not in INTENT_SCHEMA["properties"]["intent"]["enum"]:
        raise IntentReplyError(f"intent reply: intent {intent!r} is not one of the allowed intents")
    if not isinstance(subs, list) or len(subs) > 8:
        raise IntentReplyError("intent reply: subtasks must be a list of at most 8 items")
    if intent in ("stop", "unknown", "unsafe"):
        if subs:
            raise IntentReplyError(f"intent reply: intent {intent!r} must have no sub-tasks")
        if intent == "stop":
            return I.Plan("stop", (), "Stopping.", text, confidence)
        why = "unsafe" if intent == "unsafe" else "unknown"
        msg = ("Sorry, I won't do that: it could hurt someone or damage something." if why == "unsafe" else
               "Sorry, I don't know how to do that.")
        return I.Plan("unknown", (), msg, text, confidence, why)
    if not subs:
        raise IntentReplyError(f"intent reply: intent {intent!r} needs at least one sub-task")
    out = []
    keys = set(INTENT_SCHEMA["properties"]["subtasks"]["items"]["required"])
    for i, s in enumerate(subs):
        where = f"subtasks[{i}]"
        if not isinstance(s, dict) or set(s) != keys:
            raise IntentReplyError(f"intent reply: {where} must have exactly the keys {sorted(keys)}")
        if s["kind"] not in I.KINDS:
            raise IntentReplyError(f"intent reply: {where}.kind must be one of {I.KINDS}, got {s['kind']!r}")
        t = I.Target(_index(s["room"], C.ROOM_TYPES, f"{where}.room"),
                     _index(s["object"], C.OBJECT_CLASSES, f"{where}.object"),
                     _index(s["colour"], C.COLOURS, f"{where}.colour"))
        if s["kind"] == "follow":
            instr = s["instruction"]
            if not isinstance(instr, str) or not instr.strip():
                raise IntentReplyError(f"intent reply: {where}.instruction must be the route text")
            out.append(I.follow_subtask(instr, P.parse(instr)))
        else:
            if t.empty:
                raise IntentReplyError(f"intent reply: {where} ({s['kind']}) names no room, object or colour")
            out.append(I.goal_subtask(s["kind"], t))
    say = ", then ".join(x.describe() for x in out)
    return I.Plan(intent if len(out) == 1 or intent == "follow" else "compound", tuple(out), f"Okay: I will {say}.",
                  text, confidence)


@dataclasses.dataclass
class ChatIntentPlanner:
    """Intents from an OpenAI-compatible chat-completions ``url``; falls back to ``fallback``, counted in
    ``stats`` (the tier-3 chat planner's ``PlannerStats``)."""

    url: str
    model: str = "local"
    timeout_s: float = 30.0
    api_key: str | None = None
    fallback: RulePlanner = RulePlanner()
    name: str = "chat"
    stats: ZP.PlannerStats = dataclasses.field(default_factory=ZP.PlannerStats)

    def __post_init__(self):
        if not self.url.startswith(("http://", "https://")):
            raise ValueError(f"ChatIntentPlanner.url must be an http(s) URL, got {self.url!r}")

    def request_body(self, text: str) -> dict:
        return {"model": self.model, "temperature": 0,
                "messages": [{"role": "system", "content": INTENT_PROMPT},
                             {"role": "user", "content": f"Command: {text}"}],
                "response_format": {"type": "json_schema",
                                    "json_schema": {"name": "intent", "schema": INTENT_SCHEMA, "strict": True}}}

    def plan(self, text: str, confidence: float | None = None) -> I.Plan:
        if confidence is not None and confidence < self.fallback.min_confidence:
            return self.fallback.plan(text, confidence)  # ask again: the same rule as without a server
        self.stats.requests += 1
        try:
            out = validate_intent(ZP.chat_content(self.url, self.request_body(text), self.timeout_s, self.api_key),
                                  text, confidence)
        except (IntentReplyError, ZP.PlanReplyError, OSError, urllib.error.URLError) as e:
            self.stats.fallbacks += 1
            if len(self.stats.errors) < 5:
                self.stats.errors.append(str(e))
            return self.fallback.plan(text, confidence)
        self.stats.valid += 1
        return out


# ----------------------------------------------------------------------------- the front end


@dataclasses.dataclass
class Heard:
    plan: I.Plan
    asr_s: float
    plan_s: float


@dataclasses.dataclass
class FrontEnd:
    asr: object  # an ASR engine
    planner: object = dataclasses.field(default_factory=RulePlanner)

    def hear(self, audio, sample_rate: int) -> Heard:
        t0 = time.perf_counter()
        text, conf = self.asr.transcribe(audio, sample_rate)
        t1 = time.perf_counter()
        plan = self.planner.plan(text, conf)
        return Heard(plan, t1 - t0, time.perf_counter() - t1)

    def hear_file(self, path) -> Heard:
        x, rate = A.read_audio(path)
        return self.hear(x, rate)

    def read(self, text: str) -> Heard:
        t1 = time.perf_counter()
        plan = self.planner.plan(text, None)
        return Heard(plan, 0.0, time.perf_counter() - t1)
