"""Corpus BLEU (Papineni et al. 2002) and simple statistics of generated instructions.

``corpus_bleu(hypotheses, references)``: each hypothesis is a token list, each entry of ``references`` the list of
its reference token lists (R2R: the three instructions of a path). Per order n = 1..4, the clipped n-gram counts
(a hypothesis n-gram counts at most as often as it occurs in the reference that has it most often) and the
hypothesis n-gram counts are summed over the whole corpus, p_n = clipped / total; the brevity penalty uses the
corpus hypothesis length c and the sum r over segments of the reference length closest to the hypothesis length
(the shorter on a tie): BP = 1 if c > r else exp(1 - r / c). BLEU-N = BP * exp(mean_n log p_n), 0 when some
p_n is 0 (no smoothing). Tokens are whatever the caller gives (the project's tokenizer: lower-cased words and
punctuation marks).

``instruction_stats(texts)``: words per instruction (as ``speaker.word_count``: punctuation excluded) and the
vocabulary used.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Sequence

from vlnjax.env.language.speaker import word_count
from vlnjax.env.language.tokenizer import tokenize


def ngram_counts(tokens: Sequence[str], n: int) -> Counter:
    """Counter of the n-grams (tuples) of ``tokens``."""
    return Counter(tuple(tokens[i: i + n]) for i in range(len(tokens) - n + 1))


def closest_ref_length(hyp_len: int, ref_lens: Sequence[int]) -> int:
    """The reference length closest to ``hyp_len`` (the shorter one on a tie)."""
    return min(ref_lens, key=lambda r: (abs(r - hyp_len), r))


def corpus_bleu(hypotheses: Sequence[Sequence[str]], references: Sequence[Sequence[Sequence[str]]],
                max_n: int = 4) -> dict:
    """{"bleu", "precisions" [max_n], "brevity_penalty", "hyp_len", "ref_len"} of a tokenised corpus."""
    if len(hypotheses) != len(references):
        raise ValueError(f"corpus_bleu: {len(hypotheses)} hypotheses for {len(references)} reference sets")
    if not isinstance(max_n, int) or max_n < 1:
        raise ValueError(f"corpus_bleu: max_n must be a positive int, got {max_n!r}")
    clipped, total = [0] * max_n, [0] * max_n
    c = r = 0
    for i, (hyp, refs) in enumerate(zip(hypotheses, references)):
        if not refs:
            raise ValueError(f"corpus_bleu: hypothesis {i} has no reference")
        hyp = list(hyp)
        c += len(hyp)
        r += closest_ref_length(len(hyp), [len(x) for x in refs])
        for n in range(1, max_n + 1):
            h = ngram_counts(hyp, n)
            most = Counter()
            for ref in refs:
                for g, k in ngram_counts(list(ref), n).items():
                    most[g] = max(most[g], k)
            clipped[n - 1] += sum(min(k, most[g]) for g, k in h.items())
            total[n - 1] += sum(h.values())
    prec = [clipped[k] / total[k] if total[k] else 0.0 for k in range(max_n)]
    bp = 1.0 if c > r else (math.exp(1.0 - r / c) if c > 0 else 0.0)
    bleu = bp * math.exp(sum(math.log(p) for p in prec) / max_n) if min(prec) > 0 else 0.0
    return {"bleu": bleu, "precisions": prec, "brevity_penalty": bp, "hyp_len": c, "ref_len": r}


def text_bleu(hypotheses: Sequence[str], references: Sequence[Sequence[str]], max_n: int = 4) -> dict:
    """``corpus_bleu`` of raw texts, tokenised by the project's tokenizer."""
    return corpus_bleu([tokenize(h) for h in hypotheses], [[tokenize(x) for x in refs] for refs in references],
                       max_n)


def instruction_stats(texts: Sequence[str]) -> dict:
    """{"instructions", "words_mean", "words_min", "words_max", "vocabulary"} of a list of instructions (words
    without punctuation; ``vocabulary`` = distinct word tokens used)."""
    words = [word_count(t) for t in texts]
    vocab = {w for t in texts for w in tokenize(t) if w[0].isalnum()}
    n = len(words)
    return {"instructions": n, "words_mean": sum(words) / n if n else float("nan"),
            "words_min": min(words) if n else 0, "words_max": max(words) if n else 0, "vocabulary": len(vocab)}
