"""Word-level tokenizer for instructions (DESIGN 3.4).

Lower-cases, splits punctuation off words ("hallway." -> "hallway", "."), builds the vocabulary on
the *train* instructions only (words seen fewer than ``min_count`` times map to ``<unk>``), and
encodes to fixed-size int32 arrays ``[N, max_len]`` padded with ``<pad>`` = 0 and ended with
``<eos>`` (``<bos>`` first when asked). Over-long instructions are truncated (the ``<eos>`` is
kept) and unknown words map to ``<unk>``; both are counted and reported in one line per
``encode`` call, i.e. once per split, never once per instruction.
"""

from __future__ import annotations

import dataclasses
import re
from collections import Counter
from pathlib import Path

import numpy as np

from vlnjax import fileio

PAD, UNK, BOS, EOS = "<pad>", "<unk>", "<bos>", "<eos>"
SPECIALS = (PAD, UNK, BOS, EOS)
PAD_ID, UNK_ID, BOS_ID, EOS_ID = range(4)
MAX_LEN = 80
VOCAB_FORMAT = "vlnjax-vocab-1"

_TOKEN_RE = re.compile(r"[a-z0-9]+(?:'[a-z]+)?|[^\sa-z0-9]")


def tokenize(text: str) -> list[str]:
    """Lower-case words and punctuation marks: "Walk past the red chair." -> [walk, past, the, red, chair, .]"""
    if not isinstance(text, str):
        raise TypeError(f"tokenize expects a str, got {type(text).__name__}")
    return _TOKEN_RE.findall(text.lower())


@dataclasses.dataclass
class EncodeStats:
    """What ``Vocab.encode`` had to change: truncated instructions and unknown words."""

    count: int = 0  # instructions encoded
    truncated: int = 0  # instructions longer than max_len tokens (cut)
    empty: int = 0  # instructions with no tokens at all
    unknown: int = 0  # word occurrences mapped to <unk>
    unknown_words: Counter = dataclasses.field(default_factory=Counter)

    def message(self, name: str = "") -> str:
        where = f" ({name})" if name else ""
        parts = []
        if self.truncated:
            parts.append(f"{self.truncated} of {self.count} instructions longer than the maximum length were truncated")
        if self.unknown:
            top = ", ".join(f"{w!r} x{c}" for w, c in self.unknown_words.most_common(5))
            parts.append(f"{self.unknown} unknown word occurrences ({len(self.unknown_words)} distinct, e.g. {top}) mapped to <unk>")
        if self.empty:
            parts.append(f"{self.empty} empty instructions")
        return f"vlnjax tokenizer{where}: " + "; ".join(parts) if parts else ""


class Vocab:
    """Word <-> id table. Ids 0..3 are <pad>, <unk>, <bos>, <eos>; the rest by frequency then alphabetically."""

    def __init__(self, words: list[str], max_len: int = MAX_LEN, add_bos: bool = False):
        words = list(words)
        if tuple(words[:4]) != SPECIALS:
            raise ValueError(f"a Vocab must start with the special tokens {SPECIALS}, got {words[:4]}")
        if len(set(words)) != len(words):
            dup = [w for w, c in Counter(words).items() if c > 1][:5]
            raise ValueError(f"duplicate words in vocabulary: {dup}")
        if max_len < 2 + int(add_bos):
            raise ValueError(f"max_len must be at least {2 + int(add_bos)}, got {max_len}")
        self.words = words
        self.index = {w: i for i, w in enumerate(words)}
        self.max_len = int(max_len)
        self.add_bos = bool(add_bos)

    def __len__(self) -> int:
        return len(self.words)

    def __contains__(self, word: str) -> bool:
        return word in self.index

    def __eq__(self, other) -> bool:
        return isinstance(other, Vocab) and (self.words, self.max_len, self.add_bos) == (other.words, other.max_len, other.add_bos)

    @property
    def pad_id(self) -> int:
        return PAD_ID

    @property
    def unk_id(self) -> int:
        return UNK_ID

    @property
    def bos_id(self) -> int:
        return BOS_ID

    @property
    def eos_id(self) -> int:
        return EOS_ID

    # ------------------------------------------------------------------ build / io

    @classmethod
    def build(cls, texts, min_count: int = 1, max_len: int = MAX_LEN, add_bos: bool = False) -> "Vocab":
        """Vocabulary of ``texts`` (a list of str, or nested lists of str: e.g. N x 3 instructions)."""
        counts: Counter = Counter()
        for t in _flatten(texts):
            counts.update(tokenize(t))
        for s in SPECIALS:
            counts.pop(s, None)
        kept = sorted((w for w, c in counts.items() if c >= min_count), key=lambda w: (-counts[w], w))
        return cls(list(SPECIALS) + kept, max_len=max_len, add_bos=add_bos)

    def to_json(self) -> dict:
        return {"format": VOCAB_FORMAT, "max_len": self.max_len, "add_bos": self.add_bos, "words": self.words}

    @classmethod
    def from_json(cls, obj: dict, source: str = "vocab") -> "Vocab":
        if not isinstance(obj, dict) or obj.get("format") != VOCAB_FORMAT:
            raise ValueError(f"{source}: not a vlnjax vocabulary (expected field 'format' == {VOCAB_FORMAT!r})")
        for field, typ in (("words", list), ("max_len", int)):
            if not isinstance(obj.get(field), typ):
                raise ValueError(f"{source}: field {field!r} missing or not a {typ.__name__}")
        if not all(isinstance(w, str) for w in obj["words"]):
            raise ValueError(f"{source}: field 'words' must hold only strings")
        try:
            return cls(obj["words"], max_len=obj["max_len"], add_bos=bool(obj.get("add_bos", False)))
        except ValueError as e:
            raise ValueError(f"{source}: {e}") from None

    def save(self, path) -> None:
        fileio.write_json(path, self.to_json(), "vocabulary file", indent=0)

    @classmethod
    def load(cls, path) -> "Vocab":
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"vocabulary file not found: {path}")
        return cls.from_json(fileio.read_json(path, "vocabulary file", error=ValueError), str(path))

    # ------------------------------------------------------------------ encode / decode

    def encode_one(self, text: str, stats: EncodeStats | None = None) -> list[int]:
        """Ids of one instruction, [<bos>] words <eos>, cut to ``max_len`` (keeping <eos>)."""
        toks = tokenize(text)
        ids = []
        for w in toks:
            i = self.index.get(w, UNK_ID)
            if i == UNK_ID and stats is not None:
                stats.unknown += 1
                stats.unknown_words[w] += 1
            ids.append(i)
        room = self.max_len - 1 - int(self.add_bos)
        if stats is not None:
            stats.count += 1
            stats.truncated += len(ids) > room
            stats.empty += not ids
        ids = ([BOS_ID] if self.add_bos else []) + ids[:room] + [EOS_ID]
        return ids

    def encode(self, texts, *, name: str = "", report: bool = True, return_stats: bool = False):
        """Encode a list of instructions -> (tokens [N, max_len] int32, lengths [N] int32).

        Truncation and unknown words are counted (``return_stats=True`` adds the ``EncodeStats``)
        and printed once for the whole call when ``report``.
        """
        if isinstance(texts, str):
            raise TypeError("encode expects a list of instructions, got a single str (wrap it in a list)")
        texts = list(texts)
        stats = EncodeStats()
        out = np.full((len(texts), self.max_len), PAD_ID, np.int32)
        lengths = np.zeros(len(texts), np.int32)
        for n, t in enumerate(texts):
            ids = self.encode_one(t, stats)
            out[n, : len(ids)] = ids
            lengths[n] = len(ids)
        if report and (msg := stats.message(name)):
            print(msg)
        return (out, lengths, stats) if return_stats else (out, lengths)

    def decode(self, ids, strip: bool = True) -> str:
        """Text of one id sequence; stops at <eos> and drops <pad>/<bos> when ``strip``."""
        words = []
        for i in np.asarray(ids).tolist():
            if not 0 <= i < len(self.words):
                raise ValueError(f"token id {i} out of range for a vocabulary of {len(self.words)}")
            if strip and i == EOS_ID:
                break
            if strip and i in (PAD_ID, BOS_ID):
                continue
            words.append(self.words[i])
        return detokenize(words)


def detokenize(words: list[str]) -> str:
    """Join tokens back into text, attaching punctuation to the word before it."""
    out = ""
    for w in words:
        if out and not (len(w) == 1 and not w.isalnum()):
            out += " "
        out += w
    return out


def _flatten(texts):
    if isinstance(texts, str):
        yield texts
        return
    for t in texts:
        yield from _flatten(t)


def build_vocab(train_texts, min_count: int = 1, max_len: int = MAX_LEN, add_bos: bool = False) -> Vocab:
    """Vocabulary from the train instructions only (nested lists allowed)."""
    return Vocab.build(train_texts, min_count=min_count, max_len=max_len, add_bos=add_bos)


def encode(vocab: Vocab, texts, **kw):
    """``vocab.encode(texts)``: (tokens [N, max_len] int32, lengths [N] int32)."""
    return vocab.encode(texts, **kw)
