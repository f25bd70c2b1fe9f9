"""Instructions for a synthetic Dataset: speaker + tokenizer in one call (DESIGN 3.4).

``attach_language(ds, speaker_cfg)`` generates three instructions per reference path for every split,
builds the vocabulary on the train split only, and encodes every split to fixed-size arrays.
``dataset.build`` can call it and store the arrays in its cache; nothing here touches the device.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vlnjax.env.language import speaker as speaker_lib
from vlnjax.env.language import tokenizer as tok_lib


@dataclasses.dataclass
class Language:
    """Per split: ``instructions[s]`` N x k str, ``tokens[s]`` [N, k, max_len] int32, ``lengths[s]`` [N, k] int32."""

    instructions: dict[str, list[list[str]]]
    tokens: dict[str, np.ndarray]
    lengths: dict[str, np.ndarray]
    vocab: tok_lib.Vocab
    stats: dict[str, tok_lib.EncodeStats]

    def __iter__(self):  # so that ``instructions, tokens, lengths, vocab = attach_language(...)`` works
        return iter((self.instructions, self.tokens, self.lengths, self.vocab))


def encode_nested(vocab: tok_lib.Vocab, instructions: list[list[str]], name: str = "", report: bool = True):
    """N x k instructions -> (tokens [N, k, max_len], lengths [N, k], stats); one report for the lot."""
    n = len(instructions)
    k = max((len(x) for x in instructions), default=0)
    if any(len(x) != k for x in instructions):
        raise ValueError(f"{name or 'instructions'}: every path needs the same number of instructions ({k})")
    flat = [t for row in instructions for t in row]
    toks, lens, stats = vocab.encode(flat, name=name, report=report, return_stats=True)
    return toks.reshape(n, k, vocab.max_len), lens.reshape(n, k), stats


def attach_language(ds, speaker_cfg: speaker_lib.SpeakerConfig = speaker_lib.SpeakerConfig(),
                    max_len: int = tok_lib.MAX_LEN, min_count: int = 1, report: bool = True) -> Language:
    """Generate, build the vocabulary on ``train`` only, and encode every split of ``ds``.

    Returns a ``Language`` that unpacks as ``(instructions, tokens, lengths, vocab)``.
    """
    if "train" not in ds.splits:
        raise KeyError(f"attach_language needs a 'train' split to build the vocabulary; have {sorted(ds.splits)}")
    instructions = {s: speaker_lib.generate_instructions(ds.houses, ep, speaker_cfg) for s, ep in ds.splits.items()}
    vocab = tok_lib.build_vocab(instructions["train"], min_count=min_count, max_len=max_len)
    tokens, lengths, stats = {}, {}, {}
    for s, instrs in instructions.items():
        tokens[s], lengths[s], stats[s] = encode_nested(vocab, instrs, name=s, report=False)
    if report and (msg := report_message(stats)):
        print(msg)  # one line for the whole dataset
    return Language(instructions, tokens, lengths, vocab, stats)


def report_message(stats: dict[str, tok_lib.EncodeStats]) -> str:
    """One line summarising truncation / unknown words over all splits ('' when there is nothing to say)."""
    parts = [f"{s}: {m.split(': ', 1)[1]}" for s, st in stats.items() if (m := st.message(s))]
    return "vlnjax tokenizer: " + " | ".join(parts) if parts else ""
