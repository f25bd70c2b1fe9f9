"""Word-level tokenizer and vocabulary; attach_language on the tiny dataset."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_speaker import build_tiny

from vlnjax.env.language import lexicon as language
from vlnjax.env.language import speaker
from vlnjax.env.language import tokenizer as T

TRAIN = ["Walk past the red chair, then turn left.", "Exit the bedroom and stop by the blue sofa."]


def test_tokenize_lowercases_and_splits_punctuation():
    assert T.tokenize("Walk past the RED chair, then stop.") == ["walk", "past", "the", "red", "chair", ",", "then", "stop", "."]
    assert T.tokenize("  ") == []
    assert T.tokenize("Don't stop!") == ["don't", "stop", "!"]


def test_specials_and_pad_zero():
    v = T.build_vocab(TRAIN)
    assert v.words[:4] == ["<pad>", "<unk>", "<bos>", "<eos>"]
    assert v.pad_id == 0 and v.index["<pad>"] == 0
    tokens, lengths = v.encode(["Turn left."])
    assert tokens.shape == (1, T.MAX_LEN) and tokens.dtype == np.int32 and lengths.dtype == np.int32
    assert lengths[0] == 4 and tokens[0, 3] == v.eos_id and (tokens[0, 4:] == 0).all()  # turn left . <eos>
    vb = T.build_vocab(TRAIN, add_bos=True)
    tb, lb = vb.encode(["Turn left."])
    assert tb[0, 0] == vb.bos_id and lb[0] == 5


def test_round_trip():
    v = T.build_vocab(TRAIN)
    tokens, lengths = v.encode(TRAIN)
    for row, n, text in zip(tokens, lengths, TRAIN):
        assert v.decode(row) == text.lower()
        assert T.tokenize(v.decode(row[:n])) == T.tokenize(text)


def test_unknown_words_counted_and_reported_once(capsys):
    v = T.build_vocab(TRAIN)
    tokens, lengths, stats = v.encode(["Walk past the zebra.", "Walk past the giraffe and the zebra."], name="val", return_stats=True)
    assert stats.unknown == 3 and stats.unknown_words == {"zebra": 2, "giraffe": 1}
    assert tokens[0, 3] == v.unk_id
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "3 unknown" in out[0] and "(val)" in out[0]
    v.encode(["Walk past the zebra."], report=False)
    assert capsys.readouterr().out == ""


def test_truncation_at_max_len_reported_once(capsys):
    v = T.build_vocab(TRAIN)
    long = " ".join(["walk"] * 120) + "."
    tokens, lengths, stats = v.encode([long, long, "Turn left."], return_stats=True)
    assert stats.truncated == 2 and stats.count == 3
    assert lengths.tolist() == [80, 80, 4]
    assert tokens[0, 79] == v.eos_id and (tokens[0, :79] == v.index["walk"]).all()
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "2 of 3" in out[0] and "truncated" in out[0]
    # max_len is a vocabulary setting
    v8 = T.build_vocab(TRAIN, max_len=8)
    t8, l8 = v8.encode([long], report=False)
    assert t8.shape == (1, 8) and l8[0] == 8


def test_save_load_json(tmp_path):
    v = T.build_vocab(TRAIN, min_count=1)
    path = tmp_path / "vocab.json"
    v.save(path)
    assert json.loads(path.read_text())["words"][:4] == list(T.SPECIALS)
    assert T.Vocab.load(path) == v
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="bad.json"):
        T.Vocab.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text(json.dumps({"words": ["a"]}))
    with pytest.raises(ValueError, match="format"):
        T.Vocab.load(tmp_path / "other.json")
    with pytest.raises(FileNotFoundError, match="missing.json"):
        T.Vocab.load(tmp_path / "missing.json")


def test_min_count_and_input_errors():
    v = T.build_vocab(TRAIN, min_count=2)
    assert "the" in v and "chair" not in v
    with pytest.raises(TypeError):
        v.encode("a single string")


def test_attach_language_vocab_from_train_only():
    ds = build_tiny()
    lang = language.attach_language(ds, speaker.SpeakerConfig(), report=False)
    instructions, tokens, lengths, vocab = lang
    train_words = {w for row in instructions["train"] for t in row for w in T.tokenize(t)}
    assert set(vocab.words[4:]) == train_words
    for s, ep in ds.splits.items():
        assert tokens[s].shape == (ep.size, 3, T.MAX_LEN) and lengths[s].shape == (ep.size, 3)
        assert (lengths[s] >= 2).all() and (lengths[s] <= T.MAX_LEN).all()
        # padding after the end, <eos> at the end
        n = lengths[s]
        rows = np.take_along_axis(tokens[s], (n - 1)[..., None], axis=-1)[..., 0]
        assert (rows == vocab.eos_id).all()
        # words never seen in train decode as <unk> (val/test splits may hold some)
        words = [w if w in vocab else "<unk>" for w in T.tokenize(instructions[s][0][0])]
        assert vocab.decode(tokens[s][0, 0]) == T.detokenize(words)
    assert lang.stats["train"].unknown == 0 and lang.stats["train"].truncated == 0


def test_attach_language_reports_once_per_dataset(capsys):
    ds = build_tiny()
    lang = language.attach_language(ds, speaker.SpeakerConfig(seed=3), max_len=12)
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "truncated" in out[0]
    assert sum(st.truncated for st in lang.stats.values()) > 0
    assert all(t.shape[-1] == 12 for t in lang.tokens.values())


def test_dataset_report_smoke(tmp_path, capsys):
    from experiments import dataset_report

    stats = dataset_report.main(["--config", "tiny", "--out", str(tmp_path)])
    md = (tmp_path / "report.md").read_text()
    assert "Vocabulary" in md and "| train |" in md and md.count("   - ") == 9  # three sample paths
    assert "| words / instruction, mean |" in md and "R2R train (published)" in md and "`tiny` v2" in md
    # the map is written (a guarded import once turned a moved module into a silently missing map)
    assert "![top-down map](map.png)" in md and "No map" not in md
    png = (tmp_path / "map.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert f"and {tmp_path / 'map.png'}" in capsys.readouterr().out
    assert 15 <= stats["splits"]["train"]["words_mean"] <= 40
    assert tok_vocab_loads(tmp_path / "vocab.json")


def tok_vocab_loads(path):
    return len(T.Vocab.load(path)) > 10
