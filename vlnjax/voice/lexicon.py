"""The benchmark's spoken lexicon: text normalisation, word error rate, and the language models that bias the
recogniser toward it (an n-gram LM in ARPA format, a JSGF grammar, a keyword list).

- ``words(text)``: the normalised word sequence ASR output and references are compared on: lower case,
  punctuation dropped, hyphens split, digits spelled out ("90" -> "ninety"), British / American spellings merged
  ("grey" -> "gray"), the parser tokenizer's word pattern (``vlnjax.env.language.tokenizer.tokenize``).
- ``wer(ref, hyp)``: (substitutions + deletions + insertions) / len(ref) on those words (Levenshtein alignment).
- ``arpa_lm(sentences, order)``: a back-off n-gram LM with absolute discounting (D = n1 / (n1 + 2 n2) per order,
  Ney et al. 1994), back-off weights normalised so every conditional distribution sums to one, written as ARPA
  text (log10). Trained on the train split's instructions plus the command corpus (``intent.command_corpus``): the
  recogniser then prefers word sequences the benchmark uses.
- ``jsgf_grammar(sentences)``: a grammar accepting exactly the given commands (for short-command recognition).
- ``pronunciations(words, dict_path)``: the entries of a CMU-style dictionary for those words (a small dictionary
  loads fast and keeps the search to the lexicon); words the dictionary lacks are returned separately, reported.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from pathlib import Path
from typing import Iterable, Sequence

from vlnjax.env.language.tokenizer import tokenize

_ONES = ("zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "eleven", "twelve",
         "thirteen", "fourteen", "fifteen", "sixteen", "seventeen", "eighteen", "nineteen")
_TENS = ("", "", "twenty", "thirty", "forty", "fifty", "sixty", "seventy", "eighty", "ninety")
_ORDINAL_DIGITS = {"1st": "first", "2nd": "second", "3rd": "third", "4th": "fourth", "5th": "fifth"}
SPELLINGS = {"grey": "gray", "colour": "color", "centre": "center", "okay": "ok", "towards": "toward",
             "t.v.": "tv", "tv's": "tvs"}


def number_words(n: int) -> list[str]:
    """0..999 spelled out ("180" -> one hundred eighty)."""
    if n < 20:
        return [_ONES[n]]
    if n < 100:
        return [_TENS[n // 10]] + ([_ONES[n % 10]] if n % 10 else [])
    if n < 1000:
        return [_ONES[n // 100], "hundred"] + (number_words(n % 100) if n % 100 else [])
    return [str(n)]


def words(text: str) -> list[str]:
    """Normalised words of a text (see the module doc)."""
    out = []
    for t in tokenize(text.replace("-", " ").replace("_", " ")):
        if not (t[0].isalnum()):
            continue
        if t in _ORDINAL_DIGITS:
            out.append(_ORDINAL_DIGITS[t])
        elif t.isdigit():
            out.extend(number_words(int(t)))
        else:
            out.append(SPELLINGS.get(t, t))
    return out


def normalise(text: str) -> str:
    return " ".join(words(text))


def edit_counts(ref: Sequence[str], hyp: Sequence[str]) -> tuple[int, int, int]:
    """(substitutions, deletions, insertions) of a minimum-edit alignment of hyp to ref."""
    n, m = len(ref), len(hyp)
    # d[i][j] = (cost, subs, dels, ins) for ref[:i] vs hyp[:j]
    prev = [(j, 0, 0, j) for j in range(m + 1)]
    for i in range(1, n + 1):
        cur = [(i, 0, i, 0)]
        for j in range(1, m + 1):
            c, s, d, k = prev[j - 1]
            best = (c, s, d, k) if ref[i - 1] == hyp[j - 1] else (c + 1, s + 1, d, k)
            c, s, d, k = prev[j]
            if c + 1 < best[0]:
                best = (c + 1, s, d + 1, k)
            c, s, d, k = cur[j - 1]
            if c + 1 < best[0]:
                best = (c + 1, s, d, k + 1)
            cur.append(best)
        prev = cur
    return prev[m][1], prev[m][2], prev[m][3]


def wer(ref: str, hyp: str) -> float:
    """Word error rate of one hypothesis (normalised words; an empty reference: 0 if hyp is empty, else 1)."""
    r, h = words(ref), words(hyp)
    if not r:
        return float(bool(h))
    return sum(edit_counts(r, h)) / len(r)


def corpus_wer(refs: Sequence[str], hyps: Sequence[str]) -> float:
    """Total edits / total reference words over a corpus (the usual corpus-level WER)."""
    errs = tot = 0
    for r, h in zip(refs, hyps, strict=True):
        rw = words(r)
        errs += sum(edit_counts(rw, words(h)))
        tot += len(rw)
    return errs / max(tot, 1)


# ----------------------------------------------------------------------------- n-gram LM (ARPA)


def _discount(counts: dict) -> float:
    c = Counter(counts.values())
    n1, n2 = c.get(1, 0), c.get(2, 0)
    return n1 / (n1 + 2 * n2) if n1 + n2 else 0.5


def arpa_lm(sentences: Iterable[Sequence[str]], order: int = 3, vocab: Iterable[str] = ()) -> str:
    """ARPA text of a back-off n-gram LM (absolute discounting) over word sequences (each wrapped in <s> ... </s>).
    ``vocab``: extra unigrams (words the sentences lack still get a small probability)."""
    if order < 1:
        raise ValueError(f"arpa_lm: order must be >= 1, got {order}")
    grams = [defaultdict(int) for _ in range(order + 1)]  # grams[k][tuple of k words] = count
    for s in sentences:
        seq = ("<s>",) + tuple(s) + ("</s>",)
        for k in range(1, order + 1):
            for i in range(len(seq) - k + 1):
                g = seq[i:i + k]
                if k == 1 and g == ("<s>",):
                    continue
                grams[k][g] += 1
    for w in vocab:
        grams[1].setdefault((w,), 0)
    if not grams[1]:
        raise ValueError("arpa_lm: no sentences")
    # unigrams: counts + 0.5 (every word, also the extra vocabulary, keeps some mass)
    total = sum(grams[1].values()) + 0.5 * len(grams[1])
    prob = [dict() for _ in range(order + 1)]
    prob[1] = {g: (c + 0.5) / total for g, c in grams[1].items()}
    backoff = [dict() for _ in range(order + 1)]
    for k in range(2, order + 1):
        d = _discount(grams[k])
        hist = defaultdict(list)
        for g, c in grams[k].items():
            hist[g[:-1]].append((g, c))
        for h, items in hist.items():
            ch = sum(c for _, c in items)
            for g, c in items:
                prob[k][g] = (c - d) / ch
    # back-off weights: alpha(h) = (1 - sum_seen p(w|h)) / (1 - sum_seen p_lower(w|h'))
    for k in range(1, order):
        seen = defaultdict(list)
        for g in prob[k + 1]:
            seen[g[:-1]].append(g)
        hists = list(prob[k]) + ([("<s>",)] if k == 1 else [])  # <s> is a history, never a prediction
        for h in hists:
            if h not in seen:
                continue
            num = 1.0 - sum(prob[k + 1][g] for g in seen[h])
            den = 1.0 - sum(_p(prob, backoff, g[1:]) for g in seen[h])
            backoff[k][h] = max(num, 1e-12) / max(den, 1e-12)
    lines = ["\\data\\"] + [f"ngram {k}={len(prob[k]) + (1 if k == 1 else 0)}" for k in range(1, order + 1)] + [""]
    for k in range(1, order + 1):
        lines.append(f"\\{k}-grams:")
        if k == 1:
            bo = backoff[1].get(("<s>",), 1.0)
            lines.append(f"-99.0000 <s> {math.log10(bo):.4f}")
        for g in sorted(prob[k]):
            p = f"{math.log10(prob[k][g]):.4f}"
            if k < order and g in backoff[k]:
                lines.append(f"{p} {' '.join(g)} {math.log10(backoff[k][g]):.4f}")
            else:
                lines.append(f"{p} {' '.join(g)}")
        lines.append("")
    lines.append("\\end\\")
    return "\n".join(lines) + "\n"


def _p(prob, backoff, g: tuple) -> float:
    """p(g[-1] | g[:-1]) under the back-off model of the orders below len(g)'s weights (normalisation)."""
    k = len(g)
    if g in prob[k]:
        return prob[k][g]
    if k == 1:
        return 0.0
    return backoff[k - 1].get(g[:-1], 1.0) * _p(prob, backoff, g[1:])


class ArpaModel:
    """An ARPA back-off LM read back (for tests and scoring): ``logp(history, word)`` in log10."""

    def __init__(self, arpa: str):
        self.prob: dict[tuple, float] = {}
        self.bo: dict[tuple, float] = {}
        self.order = section = 0
        for line in arpa.splitlines():
            line = line.strip()
            if line.startswith("\\") and line.endswith("-grams:"):
                section = int(line[1:line.index("-")])
                self.order = max(self.order, section)
                continue
            if not line or line.startswith("\\") or line.startswith("ngram") or section == 0:
                continue
            parts = line.split()
            g = tuple(parts[1:1 + section])
            self.prob[g] = float(parts[0])
            if len(parts) > 1 + section:
                self.bo[g] = float(parts[1 + section])

    def logp(self, history: Sequence[str], word: str) -> float:
        g = tuple(history)[-(self.order - 1):] + (word,) if self.order > 1 else (word,)
        return self._lp(g)

    def _lp(self, g: tuple) -> float:
        if g in self.prob:
            return self.prob[g]
        if len(g) == 1:
            return -99.0
        return self.bo.get(g[:-1], 0.0) + self._lp(g[1:])

    def vocab(self) -> list[str]:
        return sorted(g[0] for g in self.prob if len(g) == 1 and g[0] != "<s>")


# ----------------------------------------------------------------------------- grammar, keywords, dictionary


def jsgf_grammar(sentences: Iterable[Sequence[str]], name: str = "commands") -> str:
    """A JSGF grammar whose public rule is the alternation of the given word sequences (deduplicated)."""
    alts = sorted({" ".join(s) for s in sentences if s})
    if not alts:
        raise ValueError("jsgf_grammar: no sentences")
    return f"#JSGF V1.0;\ngrammar {name};\npublic <command> = " + " | ".join(f"( {a} )" for a in alts) + " ;\n"


def read_dictionary(path) -> dict[str, list[str]]:
    """A CMU-style pronunciation dictionary: word -> its lines (``word phones`` and ``word(2) phones`` variants)."""
    out: dict[str, list[str]] = defaultdict(list)
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            parts = line.split(maxsplit=1)
            if len(parts) != 2:
                continue
            w = parts[0]
            base = w.split("(")[0]
            out[base].append(f"{w} {parts[1].strip()}")
    return out


def pronunciations(vocab: Iterable[str], dictionary: dict[str, list[str]]) -> tuple[str, list[str]]:
    """(dictionary text of the words the dictionary has, sorted list of the words it lacks)."""
    lines, missing = [], []
    for w in sorted(set(vocab)):
        if w in dictionary:
            lines.extend(dictionary[w])
        else:
            missing.append(w)
    return "\n".join(lines) + "\n", missing


def write_model_files(folder: Path, arpa: str | None, dict_text: str, jsgf: str | None = None) -> dict[str, Path]:
    """The LM / dictionary / grammar texts under ``folder`` (atomic writes), paths returned by kind."""
    from vlnjax import fileio

    folder = fileio.make_dirs(folder, "language model folder")
    out = {"dict": fileio.write_text(folder / "lexicon.dict", dict_text, "pronunciation dictionary")}
    if arpa is not None:
        out["lm"] = fileio.write_text(folder / "lexicon.arpa", arpa, "ARPA language model")
    if jsgf is not None:
        out["jsgf"] = fileio.write_text(folder / "commands.gram", jsgf, "JSGF grammar")
    return out
