"""Voice to action (issue 27): audio input, WER / LM, PocketSphinx on a committed WAV, the OpenAI-compatible
transcription engine against a local server, intents and compound-command plans, the chat intent planner, and the
executor on the graph (queue, stop mid-plan, equality with the one rollout)."""

from __future__ import annotations

import json
import math
import struct
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import jax
import numpy as np
import pytest

from vlnjax.env import constants as C
from vlnjax.voice import asr as ASR
from vlnjax.voice import audio as A
from vlnjax.voice import frontend as F
from vlnjax.voice import intent as I
from vlnjax.voice import lexicon as L

DATA = Path(__file__).parent / "data"
WAV = DATA / "voice_command.wav"
WAV_TEXT = (DATA / "voice_command.txt").read_text().strip()
WER_BOUND = 0.2  # the committed command (espeak-ng en-us, 150 wpm) under the command-corpus LM


@pytest.fixture(scope="module")
def engine():
    """PocketSphinx with an LM of the command corpus (no dataset needed)."""
    m = ASR.LexiconModel.build(ASR.lexicon_sentences([], I.command_corpus()), ASR.cache_dir(), "lm")
    return ASR.PocketSphinxASR(m)


# ----------------------------------------------------------------------------- audio


def test_wav_is_read_mono_and_resampled_to_16k():
    x, rate = A.read_audio(WAV)
    assert rate == 11025 and x.dtype == np.int16 and x.ndim == 1
    y = A.load_16k(WAV)
    assert abs(len(y) - math.ceil(len(x) * 16000 / 11025)) <= 1
    # a 440 Hz tone at 8 kHz keeps its frequency through the resampler; stereo channels are averaged
    t = np.arange(8000) / 8000.0
    tone = (8000 * np.sin(2 * np.pi * 440 * t)).astype(np.int16)
    st = np.stack([tone, tone // 2], 1)
    z = A.as_16k(st, 8000)
    assert len(z) == 16000
    f = np.fft.rfftfreq(len(z), 1 / 16000)[np.argmax(np.abs(np.fft.rfft(z)))]
    assert abs(f - 440) < 2
    assert np.max(np.abs(z)) == pytest.approx(0.75 * 8000, rel=0.02)


def test_flac_round_trip(tmp_path):
    sf = pytest.importorskip("soundfile")
    x = (3000 * np.sin(np.arange(4000) / 7)).astype(np.int16)
    sf.write(tmp_path / "c.flac", x, 22050, subtype="PCM_16")
    y, rate = A.read_audio(tmp_path / "c.flac")
    assert rate == 22050 and np.array_equal(x, y)
    sf.write(tmp_path / "c24.flac", x, 22050, subtype="PCM_24")
    with pytest.raises(A.AudioFormatError, match=r"c24\.flac: FLAC sample format is PCM_24"):
        A.read_audio(tmp_path / "c24.flac")


def _wav(tag: int, bits: int, channels: int = 1, rate: int = 16000, data: bytes = b"\0\0" * 10) -> bytes:
    fmt = struct.pack("<HHIIHH", tag, channels, rate, rate * channels * bits // 8, channels * bits // 8, bits)
    body = b"WAVE" + b"fmt " + struct.pack("<I", len(fmt)) + fmt + b"data" + struct.pack("<I", len(data)) + data
    return b"RIFF" + struct.pack("<I", len(body)) + body


@pytest.mark.parametrize("content, found", [
    (b"hello, this is not audio\n", "found text"),
    (b"ID3\x04\x00\x00\x00\x00\x00\x00" + b"\0" * 20, "found MP3"),
    (b"OggS\x00\x02" + b"\0" * 30, "found Ogg"),
    (b"", "found an empty file"),
    (_wav(3, 32), "WAV encoding is IEEE float"),
    (_wav(1, 8), "WAV sample width is 8 bits"),
    (_wav(1, 24), "WAV sample width is 24 bits"),
    (_wav(1, 16, data=b""), "WAV file has no samples"),
])
def test_non_wav_input_is_a_clear_error_naming_the_file(tmp_path, content, found):
    p = tmp_path / "command.bin"
    p.write_bytes(content)
    with pytest.raises(A.AudioFormatError) as e:
        A.read_audio(p)
    assert str(p) in str(e.value) and found in str(e.value)


def test_missing_and_fifo_inputs_are_refused(tmp_path):
    with pytest.raises(A.AudioFormatError, match="does not exist"):
        A.read_audio(tmp_path / "nope.wav")
    fifo = tmp_path / "pipe.wav"
    import os

    os.mkfifo(fifo)
    with pytest.raises(A.AudioFormatError, match="FIFO"):
        A.read_audio(fifo)


def test_noise_mixing_hits_the_snr():
    rng = np.random.default_rng(0)
    x = (2000 * np.sin(np.arange(16000) / 5)).astype(np.int16)
    for snr in (20.0, 10.0, 0.0):
        y = A.mix_noise(x, rng.standard_normal(len(x)), snr)
        got = 10 * np.log10(A.power(x) / A.power(y.astype(np.float64) - x))
        assert abs(got - snr) < 0.1
    b = A.babble([x, x[::-1].copy()], 8000, rng, talkers=3)
    assert b.shape == (8000,) and np.isfinite(b).all()


# ----------------------------------------------------------------------------- lexicon, WER, LM


def test_words_and_wer_by_hand():
    assert L.words("Turn 90-degrees, then stop at the grey chair.") == [
        "turn", "ninety", "degrees", "then", "stop", "at", "the", "gray", "chair"]
    assert L.wer("go to the kitchen", "go to the kitchen") == 0.0
    assert L.wer("go to the kitchen", "go the kitchen now") == pytest.approx(2 / 4)  # 1 deletion + 1 insertion
    assert L.wer("go to the kitchen", "no to a kitten") == pytest.approx(3 / 4)
    assert L.edit_counts("a b c".split(), "a x c d".split()) == (1, 0, 1)
    assert L.corpus_wer(["a b", "c d e f"], ["a b", "c"]) == pytest.approx(3 / 6)


def test_arpa_lm_distributions_sum_to_one():
    sents = [s.split() for s in ("go to the kitchen", "go to the red chair", "find the red chair",
                                 "go to the kitchen and then to the bedroom", "stop")]
    arpa = L.arpa_lm(sents, 3)
    m = L.ArpaModel(arpa)
    vocab = m.vocab()
    assert "</s>" in vocab and "kitchen" in vocab
    for h in ((), ("<s>",), ("<s>", "go"), ("go", "to"), ("the", "red"), ("red", "kitchen"), ("stop",)):
        tot = sum(10 ** m.logp(h, w) for w in vocab)
        assert tot == pytest.approx(1.0, abs=2e-3), (h, tot)
    # seen continuations beat unseen ones
    assert m.logp(("to", "the"), "kitchen") > m.logp(("to", "the"), "stop")


# ----------------------------------------------------------------------------- recognisers


def test_pocketsphinx_transcribes_the_committed_wav(engine):
    text, conf = ASR.transcribe_file(engine, WAV)
    assert L.wer(WAV_TEXT, text) <= WER_BOUND, text
    assert 0.0 <= conf <= 1.0
    # silence: nothing (or next to nothing) recognised, low confidence
    text0, conf0 = engine.transcribe(np.zeros(16000, np.int16), 16000)
    assert len(L.words(text0)) <= 1


@pytest.mark.skipif(not F.have_espeak(), reason="espeak-ng not installed")
def test_pocketsphinx_on_freshly_synthesised_commands(engine):
    cmds = ["take me to the bedroom", "find the blue sofa in the living room", "stop",
            "go to the bathroom and then to the kitchen"]
    hyps = [engine.transcribe(*F.espeak(c, "en-us", 150))[0] for c in cmds]
    assert L.corpus_wer(cmds, hyps) <= 0.3, hyps


def test_openai_transcription_engine_against_a_local_server(engine):
    from vlnjax.voice.server import TranscriptionServer

    x, rate = A.read_audio(WAV)
    direct = engine.transcribe(x, rate)[0]
    with TranscriptionServer(engine) as srv:
        assert srv.url.startswith("http://127.0.0.1:")
        client = ASR.OpenAITranscriptionASR(srv.url)
        text, conf = client.transcribe(x, rate)
        assert text == direct and conf is not None and 0.0 < conf <= 1.0
        # a bad upload is an HTTP 400 with the server's reason
        import urllib.request

        body, ctype = ASR.multipart({"model": "whisper-1"}, {"file": ("a.mp3", b"ID3\x04" + b"\0" * 40, "audio/mpeg")})
        req = urllib.request.Request(srv.url, data=body, headers={"Content-Type": ctype}, method="POST")
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(req, timeout=10)
        assert e.value.code == 400 and "not a WAV or FLAC" in json.loads(e.value.read())["error"]["message"]
        bad = ASR.OpenAITranscriptionASR(srv.url.replace("/v1/audio/transcriptions", "/v1/other"))
        with pytest.raises(ASR.ASRError, match="HTTP 404"):
            bad.transcribe(x, rate)
    with pytest.raises(ASR.ASRError, match="cannot reach"):
        ASR.OpenAITranscriptionASR("http://127.0.0.1:9/v1/audio/transcriptions", timeout_s=2).transcribe(x, rate)
    assert ASR.parse_reply(b'{"text": " hi "}') == ("hi", None)
    with pytest.raises(ASR.ASRError, match="no string field 'text'"):
        ASR.parse_reply(b'{"txt": 1}')


# ----------------------------------------------------------------------------- intents and plans

R, O, K = C.ROOM_INDEX, C.OBJECT_INDEX, C.COLOUR_INDEX


@pytest.mark.parametrize("text, intent, plan", [
    ("go to the kitchen", "navigate", [("navigate", R["kitchen"], -1, -1)]),
    ("take me to the red chair", "navigate", [("navigate", -1, O["chair"], K["red"])]),
    ("go to the kitchen and then to the bedroom", "compound",
     [("navigate", R["kitchen"], -1, -1), ("navigate", R["bedroom"], -1, -1)]),
    ("find the red chair in the living room", "find",
     [("navigate", R["living room"], -1, -1), ("find", R["living room"], O["chair"], K["red"])]),
    ("go to the kitchen then find the stove", "compound",
     [("navigate", R["kitchen"], -1, -1), ("find", -1, O["stove"], -1)]),
    ("head to the dining room, then go to the bed and stop", "compound",
     [("navigate", R["dining room"], -1, -1), ("navigate", -1, O["bed"], -1)]),
    ("could you please take me to the lounge", "navigate", [("navigate", R["living room"], -1, -1)]),
    ("where is the blue sofa", "find", [("find", -1, O["sofa"], K["blue"])]),
    ("go to the kitchen, then to the hallway and then to the bedroom", "compound",
     [("navigate", R["kitchen"], -1, -1), ("navigate", R["hallway"], -1, -1), ("navigate", R["bedroom"], -1, -1)]),
])
def test_planner_splits_compound_commands(text, intent, plan):
    p = I.plan_command(text)
    assert p.ok and p.intent == intent
    assert [(s.kind, s.target.room, s.target.obj, s.target.colour) for s in p.subtasks] == plan
    for s in p.subtasks:  # each goal sub-task is one located stop sub-goal for tier 1 / 3
        assert len(s.subgoals) == 1 and s.subgoals[0].action == "stop"


def test_route_instructions_stop_and_refusals():
    route = "Walk into the kitchen and then turn left. Stop next to the red fridge."
    p = I.plan_command(route)
    assert p.intent == "follow" and len(p.subtasks) == 1 and p.subtasks[0].instruction == route
    assert p.subtasks[0].subgoals[-1].obj == O["fridge"]
    for t in ("stop", "cancel that", "never mind", "stop right now please"):
        assert I.plan_command(t).intent == "stop", t
    for t, why in (("make me a sandwich", "unknown"), ("find the fireplace", "unknown"), ("crash into the wall", "unsafe"),
                   ("go to the kitchen as fast as you can", "unsafe"), ("", "unknown")):
        p = I.plan_command(t)
        assert not p.ok and p.refused == why and p.message.startswith("Sorry"), t
    low = I.plan_command("go to the kitchen", confidence=0.1)
    assert low.refused == "low confidence" and "say it again" in low.message


def test_chat_intent_planner_validates_and_falls_back():
    replies = [
        json.dumps({"intent": "navigate", "subtasks": [
            {"kind": "navigate", "room": "kitchen", "object": None, "colour": None, "instruction": None},
            {"kind": "find", "room": None, "object": "chair", "colour": "red", "instruction": None}]}),
        json.dumps({"intent": "navigate", "subtasks": [
            {"kind": "navigate", "room": "garage", "object": None, "colour": None, "instruction": None}]}),
        "not json",
        json.dumps({"intent": "unsafe", "subtasks": []}),
    ]

    class H(BaseHTTPRequestHandler):
        def log_message(self, *a):
            pass

        def do_POST(self):
            body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            assert body["response_format"]["json_schema"]["schema"] == F.INTENT_SCHEMA
            content = replies.pop(0)
            data = json.dumps({"choices": [{"message": {"content": content}}]}).encode()
            self.send_response(200)
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

    srv = ThreadingHTTPServer(("127.0.0.1", 0), H)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    try:
        cp = F.ChatIntentPlanner(f"http://127.0.0.1:{srv.server_address[1]}/v1/chat/completions")
        p = cp.plan("go to the kitchen then find the red chair")
        assert p.intent == "compound" and [s.kind for s in p.subtasks] == ["navigate", "find"]
        assert p.subtasks[1].target == I.Target(-1, O["chair"], K["red"])
        fb = cp.plan("go to the bedroom")  # "garage" is not a room category: the rules plan it
        assert fb.subtasks[0].target.room == R["bedroom"]
        cp.plan("go to the bedroom")  # not JSON: rules again
        assert cp.plan("ram the door").refused == "unsafe"
        assert (cp.stats.requests, cp.stats.valid, cp.stats.fallbacks) == (4, 2, 2)
        assert "garage" in cp.stats.errors[0]
    finally:
        srv.shutdown()
        srv.server_close()


# ----------------------------------------------------------------------------- the executor on the graph


@pytest.fixture(scope="module")
def graph():
    from vlnjax.train import data as data_lib
    from vlnjax.voice import agents as AG

    nd = data_lib.from_synthetic("tiny", features="none")
    houses = nd.houses
    agent = AG.tier1(houses, "tiny")
    h = 0
    types = sorted({int(houses.room_type[h, r]) for r in np.asarray(houses.vp_room[h])[np.asarray(
        houses.vp_mask[h])]})
    return nd, houses, agent, h, [C.ROOM_TYPES[t] for t in types]


def test_executor_runs_a_compound_plan_and_checks_arrival(graph):
    from vlnjax.voice import executor as EX

    nd, houses, agent, h, rooms = graph
    plan = I.plan_command(f"go to the {rooms[0]} and then to the {rooms[1]}")
    lines = []
    res = EX.Executor(agent, houses, feedback=lambda e: lines.append(e.line())).run(plan, h, 0, 0.0)
    assert not res.aborted and len(res.subtasks) == 2
    kinds = [e.kind for e in res.events]
    assert kinds[0] == "plan" and kinds[-1] == "done" and kinds.count("start") == 2
    assert len(lines) == len(res.events)  # one feedback line per event
    for r in res.subtasks:
        assert r.outcome == "arrived"
        assert r.reached == EX.reached(houses, h, r.nodes[-1], r.subtask.target)
    # consecutive edges only
    path = res.nodes
    nbr = np.asarray(houses.nbr[h])
    assert all(b in nbr[a] for a, b in zip(path, path[1:]) if a != b)


def test_a_stop_queued_mid_plan_ends_it(graph):
    from vlnjax.voice import executor as EX

    nd, houses, agent, h, rooms = graph
    plan = I.plan_command(f"go to the {rooms[0]} and then to the {rooms[1]}")
    q = EX.CommandQueue()
    # between sub-tasks: "stop" arrives as the first sub-task is reported done
    ex = EX.Executor(agent, houses, feedback=lambda e: q.put("stop") if e.kind == "arrived" else None)
    res = ex.run(plan, h, 0, 0.0, queue=q)
    assert res.aborted == "cancelled" and len(res.subtasks) == 1
    assert [e.kind for e in res.events][-2:] == ["cancelled", "done"]
    # between steps of a sub-task: a spoken "stop" (already transcribed) after the first step; another command is
    # queued for later, not obeyed
    q2 = EX.CommandQueue()
    q2.put("go to the kitchen")
    ex2 = EX.Executor(agent, houses, feedback=lambda e: q2.put(I.plan_command("stop please")) if e.kind == "start"
                      else None)
    res2 = ex2.run(plan, h, 0, 0.0, queue=q2)
    assert res2.aborted == "cancelled" and res2.subtasks[0].outcome == "cancelled"
    assert len(q2.later) == 1 and q2.later[0].subtasks[0].target.room == R["kitchen"]


def test_stepwise_execution_equals_the_one_rollout(graph):
    from vlnjax.agents.modular import policy as ModPol
    from vlnjax.env.world import types
    from vlnjax.voice import executor as EX

    nd, houses, agent, h, rooms = graph
    sp = nd.split("val_unseen")
    _, _, texts, _ = sp.tasks.per_instruction()
    ex = EX.Executor(agent, houses)
    for i in (0, 3):
        ep = types.take(types.to_numpy(sp.episodes), np.asarray([i]))
        plan = I.plan_command(texts[i])
        assert plan.intent == "follow"
        res = ex.run(plan, int(ep.house[0]), int(ep.start[0]), float(ep.heading[0]))
        instr = agent.instruction(plan.subtasks, ep.house)
        traj, tlen = ModPol.run_episodes(agent.policy, agent.params, agent.world,
                                         jax.tree_util.tree_map(np.asarray, ep), instr, jax.random.PRNGKey(0))
        assert res.nodes == [int(n) for n in np.asarray(traj)[0, : int(tlen[0])]]


def test_voice_cli_writes_its_outputs_and_refuses_bad_audio(tmp_path, capsys, graph):
    from experiments import voice as V

    out = tmp_path / "demo"
    nd, houses, agent, h, rooms = graph
    rc = V.main(["--dataset", "tiny", "--text", f"go to the {rooms[0]} and then to the {rooms[1]}", "stop",
                 "--interrupt", "--house", str(h), "--out", str(out)])
    assert rc == 0
    for f in ("transcript.json", "plan.json", "trajectory.json", "metrics.json", "feedback.txt", "map.png"):
        assert (out / f).stat().st_size > 0, f
    fb = (out / "feedback.txt").read_text().splitlines()
    assert fb[0].startswith("[plan]") and any(x.startswith("[cancelled]") for x in fb)
    m = json.loads((out / "metrics.json").read_text())
    assert m["aborted"] == ["cancelled"] and len(m["subtasks"]) == 1
    bad = tmp_path / "cmd.wav"
    bad.write_text("not audio")
    assert V.main(["--dataset", "tiny", "--wav", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and str(bad) in err and "not a WAV or FLAC file (found text)" in err
