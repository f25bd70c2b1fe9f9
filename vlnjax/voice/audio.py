"""Audio in and out for the voice front end: WAV / FLAC 16-bit PCM at any rate -> mono int16 at 16 kHz.

``read_audio(path)`` returns ``(samples [N] int16, sample_rate)`` as stored (channels averaged to mono);
``load_16k(path)`` also resamples to 16 kHz (``resample``: polyphase filtering, ``scipy.signal.resample_poly``),
the rate the recognisers expect. Anything else is an ``AudioFormatError`` naming the file and what was found: a
missing / non-regular file, a file that is neither RIFF/WAVE nor FLAC (MP3, Ogg, text ...), a WAV that is not
integer PCM (float, A-law, ...), a sample width other than 16 bits, a truncated or empty file.

- WAV is parsed here (RIFF chunks; ``WAVE_FORMAT_PCM`` and ``WAVE_FORMAT_EXTENSIBLE`` with the PCM sub-format), so
  the error says exactly which field was wrong;
- FLAC is decoded by ``soundfile`` (libsndfile, whose manylinux wheel ships the library: no system package
  needed); its subtype must be ``PCM_16``.

``mix_noise`` adds noise at a given SNR (white Gaussian, or "babble": other utterances summed), the noisy
conditions of ``experiments.voice_results``; ``write_wav`` writes 16-bit mono PCM atomically (``vlnjax.fileio``).
"""

from __future__ import annotations

import io
import math
import struct
from pathlib import Path

import numpy as np

from vlnjax import fileio

TARGET_RATE = 16000
_PCM, _EXTENSIBLE = 0x0001, 0xFFFE
_FORMAT_NAMES = {0x0001: "integer PCM", 0x0003: "IEEE float", 0x0006: "A-law", 0x0007: "mu-law",
                 0x0002: "Microsoft ADPCM", 0x0011: "IMA ADPCM", 0x0055: "MPEG layer 3", 0xFFFE: "extensible"}
# the PCM sub-format GUID of WAVE_FORMAT_EXTENSIBLE: 00000001-0000-0010-8000-00aa00389b71
_PCM_GUID = bytes.fromhex("0100000000001000800000aa00389b71")


class AudioFormatError(ValueError):
    """An audio input that cannot be used; the message names the file and what was found."""


def _sniff(head: bytes) -> str:
    if head[:4] == b"RIFF" and head[8:12] == b"WAVE":
        return "wav"
    if head[:4] == b"fLaC":
        return "flac"
    for magic, name in ((b"ID3", "MP3 (ID3 tag)"), (b"OggS", "Ogg"), (b"RIFF", "RIFF but not WAVE"),
                        (b"\xff\xfb", "MP3"), (b"\xff\xf3", "MP3"), (b"\xff\xf2", "MP3"), (b"FORM", "AIFF"),
                        (b"\x1aE\xdf\xa3", "Matroska / WebM"), (b"\x89PNG", "PNG image"), (b"%PDF", "PDF"),
                        (b"PK\x03\x04", "zip archive")):
        if head.startswith(magic):
            return name
    if head[4:8] == b"ftyp":
        return "MP4 / M4A"
    if not head:
        return "an empty file"
    try:
        head.decode("utf-8")
        return "text"
    except UnicodeDecodeError:
        return f"unknown data (first bytes {head[:8].hex(' ')})"


def parse_wav(data: bytes, name: str = "<bytes>") -> tuple[np.ndarray, int]:
    """RIFF/WAVE bytes -> (int16 [N, C] samples, sample rate). 16-bit integer PCM only."""
    if len(data) < 12 or data[:4] != b"RIFF" or data[8:12] != b"WAVE":
        raise AudioFormatError(f"{name}: not a WAV file (no RIFF/WAVE header; found {_sniff(data[:16])})")
    pos, fmt, pcm = 12, None, None
    while pos + 8 <= len(data):
        cid, size = data[pos:pos + 4], struct.unpack("<I", data[pos + 4:pos + 8])[0]
        body = data[pos + 8:pos + 8 + size]
        if cid == b"fmt ":
            if len(body) < 16:
                raise AudioFormatError(f"{name}: WAV fmt chunk is {len(body)} bytes, expected >= 16")
            tag, channels, rate, _, _, bits = struct.unpack("<HHIIHH", body[:16])
            if tag == _EXTENSIBLE and len(body) >= 40:
                tag = _PCM if body[24:40] == _PCM_GUID else -1
            fmt = (tag, channels, rate, bits)
        elif cid == b"data":
            pcm = body
            if len(body) < size:  # a truncated data chunk (e.g. a streamed header with size 0xFFFFFFFF): keep it
                pcm = body[: len(body) - len(body) % 2]
        pos += 8 + size + (size & 1)
    if fmt is None:
        raise AudioFormatError(f"{name}: WAV file has no fmt chunk")
    tag, channels, rate, bits = fmt
    if tag != _PCM:
        what = _FORMAT_NAMES.get(tag, f"format tag {tag:#06x}") if tag != -1 else "extensible, non-PCM sub-format"
        raise AudioFormatError(f"{name}: WAV encoding is {what}; only 16-bit integer PCM is supported (convert it, "
                               f"e.g. `sox IN -b 16 -e signed-integer OUT.wav`)")
    if bits != 16:
        raise AudioFormatError(f"{name}: WAV sample width is {bits} bits; only 16-bit PCM is supported (convert it, "
                               f"e.g. `sox IN -b 16 OUT.wav`)")
    if channels < 1:
        raise AudioFormatError(f"{name}: WAV has {channels} channels")
    if not 1000 <= rate <= 384000:
        raise AudioFormatError(f"{name}: WAV sample rate {rate} Hz is out of range (1000..384000)")
    if pcm is None:
        raise AudioFormatError(f"{name}: WAV file has no data chunk")
    frame = 2 * channels
    n = len(pcm) // frame
    if n == 0:
        raise AudioFormatError(f"{name}: WAV file has no samples")
    x = np.frombuffer(pcm[: n * frame], "<i2").reshape(n, channels)
    return x, rate


def _read_flac(source, name) -> tuple[np.ndarray, int]:
    """FLAC (a path or a file object) -> (int16 [N, C], rate) by soundfile; 16-bit PCM only."""
    try:
        import soundfile as sf
    except ImportError:
        raise AudioFormatError(f"{name}: FLAC needs the 'soundfile' package (pip install 'vlnjax[voice]'); or convert "
                               "it to a 16-bit WAV (`sox IN.flac -b 16 OUT.wav`)") from None
    try:
        with sf.SoundFile(source) as f:
            if f.subtype != "PCM_16":
                raise AudioFormatError(f"{name}: FLAC sample format is {f.subtype}; only 16-bit PCM is supported")
            x, rate = f.read(dtype="int16", always_2d=True), f.samplerate
    except RuntimeError as e:
        raise AudioFormatError(f"{name}: not a readable FLAC file ({e})") from None
    if x.shape[0] == 0:
        raise AudioFormatError(f"{name}: FLAC file has no samples")
    return x, int(rate)


def read_audio(path) -> tuple[np.ndarray, int]:
    """(mono int16 [N], sample rate) of a WAV or FLAC file (16-bit PCM); ``AudioFormatError`` otherwise."""
    p = fileio.require_file(path, "audio file", AudioFormatError)
    with open(p, "rb") as f:
        head = f.read(16)
    kind = _sniff(head)
    if kind == "wav":
        x, rate = parse_wav(p.read_bytes(), str(p))
    elif kind == "flac":
        x, rate = _read_flac(str(p), p)
    else:
        raise AudioFormatError(f"{p}: not a WAV or FLAC file (found {kind}); give 16-bit PCM WAV or FLAC")
    return to_mono(x), rate


def to_mono(x: np.ndarray) -> np.ndarray:
    """int16 [N, C] (or [N]) -> int16 [N], channels averaged."""
    x = np.asarray(x)
    if x.ndim == 1:
        return x.astype(np.int16)
    return np.round(x.astype(np.float64).mean(1)).astype(np.int16)


def resample(x: np.ndarray, rate: int, target: int = TARGET_RATE) -> np.ndarray:
    """int16 [N] at ``rate`` -> int16 [M] at ``target`` (polyphase anti-aliased; M = ceil(N * target / rate))."""
    if rate == target:
        return np.asarray(x, np.int16)
    from scipy.signal import resample_poly

    g = math.gcd(int(rate), int(target))
    y = resample_poly(np.asarray(x, np.float64), target // g, rate // g)
    return np.clip(np.round(y), -32768, 32767).astype(np.int16)


def load_16k(path) -> np.ndarray:
    """A WAV / FLAC file as mono int16 at 16 kHz."""
    x, rate = read_audio(path)
    return resample(x, rate)


def as_16k(audio, sample_rate: int) -> np.ndarray:
    """Samples (int16, or float in [-1, 1]; [N] or [N, C]) at any rate -> mono int16 [M] at 16 kHz."""
    x = np.asarray(audio)
    if x.size == 0:
        raise AudioFormatError("audio: no samples")
    if not isinstance(sample_rate, (int, np.integer)) or not 1000 <= sample_rate <= 384000:
        raise AudioFormatError(f"audio: sample_rate must be an int in 1000..384000 Hz, got {sample_rate!r}")
    if np.issubdtype(x.dtype, np.floating):
        if not np.isfinite(x).all():
            raise AudioFormatError("audio: float samples contain NaN or Inf")
        x = np.clip(np.round(x * 32767.0), -32768, 32767).astype(np.int16)
    elif x.dtype != np.int16:
        raise AudioFormatError(f"audio: samples must be int16 or float, got {x.dtype}")
    return resample(to_mono(x), int(sample_rate))


def wav_bytes(x: np.ndarray, rate: int = TARGET_RATE) -> bytes:
    """16-bit mono PCM WAV bytes of int16 samples [N]."""
    pcm = np.asarray(x, "<i2").tobytes()
    hdr = b"RIFF" + struct.pack("<I", 36 + len(pcm)) + b"WAVE"
    fmt = b"fmt " + struct.pack("<IHHIIHH", 16, _PCM, 1, rate, rate * 2, 2, 16)
    return hdr + fmt + b"data" + struct.pack("<I", len(pcm)) + pcm


def write_wav(path, x: np.ndarray, rate: int = TARGET_RATE) -> Path:
    return fileio.write_bytes(path, wav_bytes(x, rate), "WAV file")


def power(x: np.ndarray) -> float:
    return float(np.mean(np.asarray(x, np.float64) ** 2))


def mix_noise(x: np.ndarray, noise: np.ndarray, snr_db: float) -> np.ndarray:
    """int16 x [N] plus ``noise`` (float, tiled / cut to N) scaled so that 10 log10(P_x / P_noise) = snr_db (P over
    the whole utterance, silences included); clipped to int16."""
    x = np.asarray(x, np.float64)
    n = np.resize(np.asarray(noise, np.float64), x.shape)
    pn = power(n)
    if pn <= 0:
        raise ValueError("mix_noise: the noise is silent")
    scale = math.sqrt(power(x) / (pn * 10.0 ** (snr_db / 10.0)))
    return np.clip(np.round(x + scale * n), -32768, 32767).astype(np.int16)


def white_noise(n: int, rng: np.random.Generator) -> np.ndarray:
    return rng.standard_normal(n)


def babble(others: list[np.ndarray], n: int, rng: np.random.Generator, talkers: int = 4) -> np.ndarray:
    """Babble noise [n]: ``talkers`` other utterances (random picks, random offsets, each normalised to unit power)
    summed. ``others``: int16 utterances at the same rate."""
    if not others:
        raise ValueError("babble: needs other utterances")
    out = np.zeros(n)
    for _ in range(talkers):
        u = np.asarray(others[int(rng.integers(len(others)))], np.float64)
        u = np.roll(np.resize(u, n), int(rng.integers(n)))
        out += u / math.sqrt(max(power(u), 1e-9))
    return out


def decode_bytes(data: bytes, name: str = "<upload>") -> tuple[np.ndarray, int]:
    """(mono int16, rate) of WAV or FLAC bytes (an upload): as ``read_audio``."""
    kind = _sniff(data[:16])
    if kind == "wav":
        x, rate = parse_wav(data, name)
        return to_mono(x), rate
    if kind == "flac":
        x, rate = _read_flac(io.BytesIO(data), name)
        return to_mono(x), rate
    raise AudioFormatError(f"{name}: not a WAV or FLAC file (found {kind})")
