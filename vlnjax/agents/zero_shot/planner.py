"""Planners: instruction text -> the ordered sub-goals (``parser.SubGoal``) the zero-shot navigator consumes. Host side.

``Planner`` is anything with ``plan(text) -> tuple[SubGoal, ...]`` (the last one is the stop clause, action
"stop"). Two implementations:

- ``ParserPlanner`` (the default): the tier-1 rule-based parser (``vlnjax.env.language.parser.parse``).
- ``ChatPlanner``: a language-model planner behind an OpenAI-compatible chat-completions endpoint given by URL (a
  user's local model server: ``POST {url}`` with ``{"model", "messages", "temperature": 0, "response_format"}``, the
  reply's ``choices[0].message.content`` read as JSON). The prompt (``SYSTEM_PROMPT``) gives the closed vocabulary of
  actions, directions, colours, objects and rooms and asks for ``REPLY_SCHEMA``::

      {"subgoals": [{"action": "enter", "direction": "none", "colour": null, "object": null, "room": "kitchen"},
                    ..., {"action": "stop", ...}]}

  ``validate_reply`` checks it strictly (``PlanReplyError`` naming the field and value); a malformed reply, an HTTP
  error or a timeout falls back to the parser for that instruction and is counted in ``ChatPlanner.stats``. Only the
  standard library's ``urllib`` is used; nothing is sent anywhere but the given URL.
"""

from __future__ import annotations

import dataclasses
import json
import urllib.error
import urllib.request
from typing import Protocol, Sequence

from vlnjax.env import constants as C
from vlnjax.env.language import parser as P

MAX_REPLY_SUBGOALS = 16


class PlanReplyError(ValueError):
    """A planner reply that is not a valid plan (the message names the field and the value)."""


class Planner(Protocol):
    name: str

    def plan(self, text: str) -> tuple[P.SubGoal, ...]: ...


@dataclasses.dataclass(frozen=True)
class ParserPlanner:
    """The tier-1 rule-based parser as a planner."""

    name: str = "parser"

    def plan(self, text: str) -> tuple[P.SubGoal, ...]:
        return P.parse(text).subgoals


def plan_all(planner: Planner, texts: Sequence[str]) -> list[tuple[P.SubGoal, ...]]:
    """Plans of many instructions (duplicates planned once: R2R has 3 instructions per path, some repeated)."""
    cache: dict[str, tuple[P.SubGoal, ...]] = {}
    for t in texts:
        if t not in cache:
            cache[t] = planner.plan(t)
    return [cache[t] for t in texts]


# ----------------------------------------------------------------------------- the chat-completions adapter

REPLY_SCHEMA = {
    "type": "object",
    "additionalProperties": False,
    "required": ["subgoals"],
    "properties": {"subgoals": {"type": "array", "minItems": 1, "maxItems": MAX_REPLY_SUBGOALS, "items": {
        "type": "object", "additionalProperties": False,
        "required": ["action", "direction", "colour", "object", "room"],
        "properties": {
            "action": {"enum": list(P.ACTIONS)},
            "direction": {"enum": list(P.DIRECTIONS)},
            "colour": {"enum": list(C.COLOURS) + [None]},
            "object": {"enum": list(C.OBJECT_CLASSES) + [None]},
            "room": {"enum": list(C.ROOM_TYPES) + [None]},
        }}}},
}

SYSTEM_PROMPT = (
    "You turn a navigation instruction for an indoor robot into the ordered list of its sub-goals. Reply with one "
    "JSON object and nothing else, matching this JSON schema:\n" + json.dumps(REPLY_SCHEMA) + "\n"
    "Rules: one sub-goal per landmark, room or turn, in the order the instruction gives them. action: 'enter' a "
    "room, 'exit' a room, 'pass' a landmark, 'go' to a landmark or through a room, 'turn' (with a direction), "
    "'stop'. direction: the side or turn the instruction states for that sub-goal, else 'none'. colour / object / "
    "room: the landmark's colour and object class and the room category, each from the lists above or null. The "
    "last sub-goal, and only the last, has action 'stop', with the landmark or room where the robot must stop (all "
    "null when the instruction names none).")


def _index(value, table: Sequence[str], field: str, where: str) -> int:
    if value is None:
        return -1
    if not isinstance(value, str) or value not in table:
        raise PlanReplyError(f"planner reply: {where}.{field} must be one of {list(table)} or null, got {value!r}")
    return list(table).index(value)


def validate_reply(content: str) -> tuple[P.SubGoal, ...]:
    """The sub-goals of a reply's message content (a JSON string), strictly against ``REPLY_SCHEMA`` plus: exactly
    the last sub-goal has action "stop". Raises ``PlanReplyError`` otherwise."""
    try:
        obj = json.loads(content)
    except (TypeError, json.JSONDecodeError) as e:
        raise PlanReplyError(f"planner reply: content is not JSON ({e}): {str(content)[:80]!r}") from None
    if not isinstance(obj, dict) or set(obj) != {"subgoals"}:
        keys = sorted(obj) if isinstance(obj, dict) else type(obj).__name__
        raise PlanReplyError(f"planner reply: expected an object with exactly the key 'subgoals', got {keys}")
    subs = obj["subgoals"]
    if not isinstance(subs, list) or not 1 <= len(subs) <= MAX_REPLY_SUBGOALS:
        n = len(subs) if isinstance(subs, list) else type(subs).__name__
        raise PlanReplyError(f"planner reply: subgoals must be a list of 1..{MAX_REPLY_SUBGOALS} items, got {n}")
    fields = ("action", "direction", "colour", "object", "room")
    out = []
    for i, s in enumerate(subs):
        where = f"subgoals[{i}]"
        if not isinstance(s, dict) or set(s) != set(fields):
            keys = sorted(s) if isinstance(s, dict) else type(s).__name__
            raise PlanReplyError(f"planner reply: {where} must have exactly the keys {list(fields)}, got {keys}")
        action, direction = s["action"], s["direction"]
        if action not in P.ACTIONS:
            raise PlanReplyError(f"planner reply: {where}.action must be one of {list(P.ACTIONS)}, got {action!r}")
        if direction not in P.DIRECTIONS:
            raise PlanReplyError(f"planner reply: {where}.direction must be one of {list(P.DIRECTIONS)}, got "
                                 f"{direction!r}")
        is_last = i == len(subs) - 1
        if (action == "stop") != is_last:
            raise PlanReplyError(f"planner reply: {where}.action is {action!r}; exactly the last sub-goal must be "
                                 "'stop'")
        out.append(P.SubGoal(action, direction, _index(s["colour"], C.COLOURS, "colour", where),
                             _index(s["object"], C.OBJECT_CLASSES, "object", where),
                             _index(s["room"], C.ROOM_TYPES, "room", where), 0, ""))
    return tuple(out)


def chat_content(url: str, body: dict, timeout_s: float, api_key: str | None = None) -> str:
    """POST a chat-completions request body to ``url``; the reply's ``choices[0].message.content``. Raises
    ``PlanReplyError`` (not a chat-completions reply) or ``OSError`` / ``urllib.error.URLError`` (HTTP, network)."""
    headers = {"Content-Type": "application/json"}
    if api_key:
        headers["Authorization"] = f"Bearer {api_key}"
    req = urllib.request.Request(url, data=json.dumps(body).encode(), headers=headers, method="POST")
    with urllib.request.urlopen(req, timeout=timeout_s) as r:
        raw = r.read()
    try:
        reply = json.loads(raw)
        return reply["choices"][0]["message"]["content"]
    except (json.JSONDecodeError, KeyError, IndexError, TypeError) as e:
        raise PlanReplyError(f"planner reply: not a chat-completions response ({type(e).__name__}: {e})") from None


@dataclasses.dataclass
class PlannerStats:
    requests: int = 0
    valid: int = 0
    fallbacks: int = 0  # malformed replies, HTTP errors and timeouts: planned by the parser instead
    errors: list = dataclasses.field(default_factory=list)  # the first few reasons


@dataclasses.dataclass
class ChatPlanner:
    """A language-model planner at an OpenAI-compatible chat-completions ``url`` (e.g.
    ``http://127.0.0.1:8000/v1/chat/completions``); falls back to ``fallback`` per instruction, counted."""

    url: str
    model: str = "local"
    timeout_s: float = 30.0
    api_key: str | None = None
    fallback: Planner = ParserPlanner()
    name: str = "chat"
    stats: PlannerStats = dataclasses.field(default_factory=PlannerStats)

    def __post_init__(self):
        if not self.url.startswith(("http://", "https://")):
            raise ValueError(f"ChatPlanner.url must be an http(s) URL, got {self.url!r}")

    def request_body(self, text: str) -> dict:
        return {"model": self.model, "temperature": 0,
                "messages": [{"role": "system", "content": SYSTEM_PROMPT},
                             {"role": "user", "content": f"Instruction: {text}"}],
                "response_format": {"type": "json_schema",
                                    "json_schema": {"name": "plan", "schema": REPLY_SCHEMA, "strict": True}}}

    def ask(self, text: str) -> tuple[P.SubGoal, ...]:
        """One request; raises ``PlanReplyError`` (bad reply) or ``OSError`` (HTTP / network)."""
        return validate_reply(chat_content(self.url, self.request_body(text), self.timeout_s, self.api_key))

    def plan(self, text: str) -> tuple[P.SubGoal, ...]:
        self.stats.requests += 1
        try:
            out = self.ask(text)
        except (PlanReplyError, OSError, urllib.error.URLError) as e:
            self.stats.fallbacks += 1
            if len(self.stats.errors) < 5:
                self.stats.errors.append(str(e))
            return self.fallback.plan(text)
        self.stats.valid += 1
        return out
