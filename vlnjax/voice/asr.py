"""Speech recognition behind one interface: ``transcribe(audio, sample_rate) -> (text, confidence)``.

``audio``: samples [N] or [N, C] (int16, or float in [-1, 1]) at any rate (resampled to 16 kHz,
``audio.as_16k``); ``transcribe_file(path)`` reads WAV / FLAC first (``audio.read_audio``: a clear error for
anything else). ``confidence`` is in [0, 1], or None where the engine reports none.

Engines:

- ``PocketSphinxASR`` (the default; offline, no network): the ``pocketsphinx`` wheel's US-English acoustic model with
  either the wheel's general LM and full CMU dictionary (``LexiconModel.general()``) or a model biased toward the
  benchmark (``LexiconModel.build``: a trigram LM over the train split's instructions and the command corpus, a
  dictionary of just their words; or a JSGF grammar of the commands). Decoder settings (chosen on val_seen
  instructions, docs/results_voice.md): language weight 10, top-16 Gaussians, dither (espeak-ng output has digital
  silence between words, whose log spectrum breaks the cepstral normalisation), seeded so results repeat.
  Confidence: the mean lattice posterior of the hypothesis' words (``ps_get_prob`` computes the lattice
  posteriors first; filler and silence words excluded).
- ``OpenAITranscriptionASR``: an OpenAI-compatible ``POST {url}`` ``/v1/audio/transcriptions`` server (a Whisper
  served locally; or ``vlnjax.voice.server``): a multipart upload (``file`` = 16 kHz mono 16-bit WAV, ``model``,
  ``response_format=verbose_json``, ``language``), JSON ``{"text": ...}`` back; confidence = exp(mean segment
  ``avg_logprob``) when the reply has segments, else None. Only ``urllib`` is used; nothing is sent anywhere but
  the given URL.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import threading
import urllib.error
import urllib.request
import uuid
from pathlib import Path
from typing import Protocol, Sequence

import numpy as np

from vlnjax.voice import audio as A
from vlnjax.voice import lexicon as L

FILLERS = ("<s>", "</s>", "<sil>")
LM_VERSION = "2"  # part of the model cache key: bump when lexicon.arpa_lm / the dictionary selection change


class ASRError(RuntimeError):
    """A recogniser that could not produce a transcript (server error, bad reply); the message says why."""


class ASR(Protocol):
    name: str

    def transcribe(self, audio, sample_rate: int) -> tuple[str, float | None]: ...


def transcribe_file(asr: ASR, path) -> tuple[str, float | None]:
    """Read a WAV / FLAC file (``audio.read_audio``) and transcribe it."""
    x, rate = A.read_audio(path)
    return asr.transcribe(x, rate)


# ----------------------------------------------------------------------------- PocketSphinx


def model_dir() -> Path:
    try:
        import pocketsphinx
    except ImportError:
        raise ImportError("the PocketSphinx engine needs the 'pocketsphinx' package: pip install 'vlnjax[voice]'") \
            from None
    return Path(pocketsphinx.get_model_path()) / "en-us"


@dataclasses.dataclass(frozen=True)
class LexiconModel:
    """What the decoder searches: an ARPA LM (or None: the wheel's general LM), a dictionary, optionally a JSGF
    grammar instead of the LM. ``name`` labels it in reports."""

    name: str
    dict_path: str
    lm_path: str | None = None
    jsgf_path: str | None = None
    missing_words: tuple[str, ...] = ()  # corpus words the CMU dictionary lacks (left out of the model, reported)

    @staticmethod
    def general() -> "LexiconModel":
        d = model_dir()
        return LexiconModel("general (pocketsphinx en-us LM)", str(d / "cmudict-en-us.dict"), str(d / "en-us.lm.bin"))

    @staticmethod
    def build(sentences: Sequence[Sequence[str]], folder, kind: str = "lm", order: int = 3,
              name: str | None = None) -> "LexiconModel":
        """A biased model over word sequences (``lexicon.words`` of each text): ``kind`` "lm" (an n-gram LM of
        ``order``) or "jsgf" (a grammar of exactly these sequences). Written under ``folder`` (a content-addressed
        subfolder, reused when it exists)."""
        if kind not in ("lm", "jsgf"):
            raise ValueError(f"LexiconModel.build: kind must be 'lm' or 'jsgf', got {kind!r}")
        cmu = L.read_dictionary(model_dir() / "cmudict-en-us.dict")
        vocab = {w for s in sentences for w in s}
        dict_text, missing = L.pronunciations(vocab, cmu)
        keep = [s for s in sentences if not set(s) & set(missing)]  # a word without pronunciation: drop the sentence
        key = hashlib.sha256(json.dumps([LM_VERSION, kind, order, sorted(" ".join(s) for s in keep)]).encode()
                             ).hexdigest()[:16]
        sub = Path(folder) / f"{kind}{order if kind == 'lm' else ''}-{key}"
        paths = {"dict": sub / "lexicon.dict", "lm": sub / "lexicon.arpa", "jsgf": sub / "commands.gram"}
        need = paths["lm"] if kind == "lm" else paths["jsgf"]
        if not need.exists():
            arpa = L.arpa_lm(keep, order) if kind == "lm" else None
            jsgf = L.jsgf_grammar(keep) if kind == "jsgf" else None
            L.write_model_files(sub, arpa, dict_text, jsgf)
        label = name or (f"biased {order}-gram LM ({len(keep)} sentences, {len(vocab) - len(missing)} words)"
                         if kind == "lm" else f"JSGF grammar ({len(set(map(tuple, keep)))} commands)")
        return LexiconModel(label, str(paths["dict"]), str(paths["lm"]) if kind == "lm" else None,
                            str(paths["jsgf"]) if kind == "jsgf" else None, tuple(missing))


@dataclasses.dataclass
class PocketSphinxASR:
    """The offline engine (see the module doc). One decoder per instance (not thread-safe: a lock serialises)."""

    model: LexiconModel
    lw: float = 10.0
    topn: int = 16
    dither: bool = True
    seed: int = 1
    name: str = "pocketsphinx"

    def __post_init__(self):
        import pocketsphinx as ps

        kw = dict(hmm=str(model_dir() / "en-us"), dict=self.model.dict_path, loglevel="ERROR", lw=self.lw,
                  topn=self.topn, dither=self.dither, seed=self.seed)
        if self.model.jsgf_path:
            kw["jsgf"] = self.model.jsgf_path
        elif self.model.lm_path:
            kw["lm"] = self.model.lm_path
        self._decoder = ps.Decoder(**kw)
        self._lock = threading.Lock()

    def transcribe(self, audio, sample_rate: int) -> tuple[str, float | None]:
        x = A.as_16k(audio, sample_rate)
        with self._lock:
            d = self._decoder
            d.start_utt()
            d.process_raw(x.tobytes(), full_utt=True)
            d.end_utt()
            hyp = d.hyp()
            if hyp is None or not hyp.hypstr.strip():
                return "", 0.0
            d.get_prob()  # computes the lattice posteriors the segments report
            post = [s.prob for s in d.seg() if s.word not in FILLERS and not s.word.startswith("[")]
        return hyp.hypstr.strip(), float(np.clip(np.mean(post), 0.0, 1.0)) if post else 0.0


# ----------------------------------------------------------------------------- OpenAI-compatible server


def multipart(fields: dict[str, str], files: dict[str, tuple[str, bytes, str]]) -> tuple[bytes, str]:
    """A multipart/form-data body and its Content-Type (``files``: name -> (filename, bytes, content type))."""
    boundary = "vlnjax-" + uuid.uuid4().hex
    out = []
    for k, v in fields.items():
        out.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode())
    for k, (fname, data, ctype) in files.items():
        out.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"; filename="{fname}"\r\n'
                   f"Content-Type: {ctype}\r\n\r\n".encode() + data + b"\r\n")
    out.append(f"--{boundary}--\r\n".encode())
    return b"".join(out), f"multipart/form-data; boundary={boundary}"


@dataclasses.dataclass
class OpenAITranscriptionASR:
    """An OpenAI-compatible transcription endpoint (``url`` = ``http://HOST:PORT/v1/audio/transcriptions``)."""

    url: str
    model: str = "whisper-1"
    language: str = "en"
    timeout_s: float = 60.0
    api_key: str | None = None
    prompt: str = ""  # optional vocabulary hint (Whisper's ``prompt``)
    name: str = "openai-transcriptions"

    def __post_init__(self):
        if not self.url.startswith(("http://", "https://")):
            raise ValueError(f"OpenAITranscriptionASR.url must be an http(s) URL, got {self.url!r}")

    def transcribe(self, audio, sample_rate: int) -> tuple[str, float | None]:
        x = A.as_16k(audio, sample_rate)
        fields = {"model": self.model, "response_format": "verbose_json", "language": self.language}
        if self.prompt:
            fields["prompt"] = self.prompt
        body, ctype = multipart(fields, {"file": ("command.wav", A.wav_bytes(x), "audio/wav")})
        headers = {"Content-Type": ctype}
        if self.api_key:
            headers["Authorization"] = f"Bearer {self.api_key}"
        req = urllib.request.Request(self.url, data=body, headers=headers, method="POST")
        try:
            with urllib.request.urlopen(req, timeout=self.timeout_s) as r:
                raw = r.read()
        except urllib.error.HTTPError as e:
            detail = e.read()[:300].decode("utf-8", "replace")
            raise ASRError(f"{self.url}: HTTP {e.code} from the transcription server: {detail}") from None
        except (urllib.error.URLError, OSError) as e:
            raise ASRError(f"{self.url}: cannot reach the transcription server ({e})") from None
        return parse_reply(raw, self.url)


def parse_reply(raw: bytes, where: str = "reply") -> tuple[str, float | None]:
    """(text, confidence) of a transcriptions reply (JSON ``{"text", "segments"?}``; confidence exp(mean
    avg_logprob) over segments weighted by duration, or None without segments)."""
    try:
        obj = json.loads(raw)
    except json.JSONDecodeError:
        raise ASRError(f"{where}: the reply is not JSON: {raw[:80]!r}") from None
    if not isinstance(obj, dict) or not isinstance(obj.get("text"), str):
        raise ASRError(f"{where}: the reply has no string field 'text' (got {str(obj)[:80]})")
    segs = obj.get("segments")
    conf = None
    if isinstance(segs, list) and segs:
        lp, w = [], []
        for s in segs:
            if isinstance(s, dict) and isinstance(s.get("avg_logprob"), (int, float)):
                lp.append(float(s["avg_logprob"]))
                w.append(max(float(s.get("end", 1.0)) - float(s.get("start", 0.0)), 1e-3))
        if lp:
            conf = float(np.clip(math.exp(np.average(lp, weights=w)), 0.0, 1.0))
    return obj["text"].strip(), conf


# ----------------------------------------------------------------------------- the benchmark's lexicon models


def cache_dir() -> Path:
    return Path(os.environ.get("VLNJAX_CACHE", Path.home() / ".cache" / "vlnjax")) / "voice"


def lexicon_sentences(instructions: Sequence[str], commands: Sequence[str]) -> list[list[str]]:
    """The biased LM's training text: normalised words of the train instructions and the command corpus."""
    return [w for w in (L.words(t) for t in list(instructions) + list(commands)) if w]
