"""Tier-3 dual encoder: InfoNCE by hand, truthful captions, disjoint pretraining houses, a tiny run, tables."""

from __future__ import annotations

import math
import random
import types

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments import pretrain_clip as exp
from vlnjax.env import constants as C
from vlnjax.env.language import captions as cap_lib
from vlnjax.env.language import speaker as S
from vlnjax.env.language import tokenizer as tok_lib
from vlnjax.env.perception import features as feat_lib
from vlnjax.env.perception import render as R
from vlnjax.env.world import dataset as D
from vlnjax.env.world import pretraining as pre_lib
from vlnjax.models import clip as clip_lib
from vlnjax.train import pretrain_clip as PC

RUN = PC.apply_overrides(PC.ClipRunConfig(), ["tiny=1", "train_houses=1", "heldout_houses=1", "views_per_viewpoint=2",
                                              "steps=40", "batch=16", "log_every=10", "seeds=2"])


# ----------------------------------------------------------------------------- InfoNCE


def _ce(logits_row, target):
    return -(logits_row[target] - math.log(sum(math.exp(x) for x in logits_row)))


def test_info_nce_matches_a_hand_computed_case():
    img = jnp.array([[1.0, 0.0], [0.0, 1.0]])
    txt = jnp.array([[1.0, 0.0], [0.6, 0.8]])
    # logits = 2 * img @ txt.T = [[2, 1.2], [0, 1.6]]
    rows = [[2.0, 1.2], [0.0, 1.6]]
    cols = [[2.0, 0.0], [1.2, 1.6]]
    want = 0.5 * ((_ce(rows[0], 0) + _ce(rows[1], 1)) / 2 + (_ce(cols[0], 0) + _ce(cols[1], 1)) / 2)
    np.testing.assert_allclose(float(clip_lib.info_nce(img, txt, 2.0)), want, rtol=1e-6)
    # both pairs show the same content: each row's / column's target is uniform over its two positives
    same = jnp.ones((2, 2), bool)
    half = lambda r: 0.5 * (_ce(r, 0) + _ce(r, 1))  # noqa: E731
    want_same = 0.5 * ((half(rows[0]) + half(rows[1])) / 2 + (half(cols[0]) + half(cols[1])) / 2)
    np.testing.assert_allclose(float(clip_lib.info_nce(img, txt, 2.0, same)), want_same, rtol=1e-6)


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def pre():
    return pre_lib.build(RUN.pretrain)


@pytest.fixture(scope="module")
def views(pre):
    """64 rendered views of the first pretraining house (semantic channel kept) and their house's objects."""
    house, node, view = PC.sample_views(pre.houses, pre.ids("train"), 4, seed=3)
    sel = np.random.default_rng(0).choice(len(house), 64, replace=False)
    house, node, view = house[sel], node[sel], view[sel]
    v = PC.render_views(pre.houses, house, node, view, R.RenderConfig(height=24, width=24))
    return v, np.asarray(pre.houses.obj_class)[house], np.asarray(pre.houses.obj_colour)[house]


@pytest.fixture(scope="module")
def trained(pre, tmp_path_factory):
    vocab = RUN.vocab()
    pairs, facts = PC.render_pairs(pre.houses, pre.ids("train"), RUN, vocab, seed=0)
    workdir = tmp_path_factory.mktemp("clip_run")
    mcfg, state, losses = PC.train(RUN, pairs, workdir=workdir, progress=False, vocab=vocab)
    return types.SimpleNamespace(vocab=vocab, pairs=pairs, facts=facts, mcfg=mcfg, state=state, losses=losses,
                                 workdir=workdir)


# ----------------------------------------------------------------------------- captions


_OBJ = {tuple(f.split()): C.OBJECT_INDEX[c] for c, forms in S.OBJECT_WORDS.items() for f in forms}
_COL = {f: C.COLOUR_INDEX[c] for c, forms in S.COLOUR_WORDS.items() for f in forms}
_ROOM = {tuple(f.split()): C.ROOM_INDEX[r] for r, forms in S.ROOM_WORDS.items() for f in forms}
_ROOM[("outdoors",)] = _ROOM[("outside",)] = C.ROOM_INDEX["outdoors"]
_POS = {tuple(f.split()): cap_lib.POSITIONS.index(p) for p, forms in cap_lib.POSITION_WORDS.items() for f in forms}


def _claims(text):
    """(objects [(class, colour or None, position or None)], rooms [category]) a caption states (parsed by hand)."""
    w = tok_lib.tokenize(text)
    objs, rooms, i = [], [], 0
    while i < len(w):
        colour = None
        j = i
        if w[j] in _COL and j + 1 < len(w):
            colour, j = _COL[w[j]], j + 1
        hit = next(((n, _OBJ[tuple(w[j:j + n])]) for n in (1, 2) if tuple(w[j:j + n]) in _OBJ), None)
        if hit is not None:
            j += hit[0]
            pos = next(((n, _POS[tuple(w[j:j + n])]) for n in (3, 1, 2) if tuple(w[j:j + n]) in _POS), None)
            if pos is not None:
                j += pos[0]
            objs.append((hit[1], colour, None if pos is None else pos[1]))
            i = j
            continue
        room = next(((n, _ROOM[tuple(w[i:i + n])]) for n in (2, 1) if tuple(w[i:i + n]) in _ROOM), None)
        if room is not None:
            rooms.append(room[1])
            i += room[0]
            continue
        assert w[i] not in _COL, f"a colour word not before an object in {text!r}"
        i += 1
    return objs, rooms


def _truth(kind, room, obj, ocls, ocol, cfg):
    """Independent NumPy reading of one view's semantic channel: visible instances and the dominant room."""
    h, w = kind.shape
    inst = []
    for o in np.unique(obj[(kind == R.OBJECT) & (obj >= 0)]):
        m = (kind == R.OBJECT) & (obj == o)
        if m.sum() >= cfg.min_object_share * h * w:
            x = np.nonzero(m)[1].mean() / w
            inst.append((int(ocls[o]), int(ocol[o]), 0 if x < 1 / 3 else (2 if x > 2 / 3 else 1)))
    surf = np.isin(kind, (R.WALL, R.FLOOR, R.CEILING)) & (room >= 0)
    counts = np.bincount(room[surf], minlength=C.NUM_ROOM_TYPES)
    dom = int(np.argmax(counts)) if counts.max() >= cfg.min_room_share * h * w else -1
    return inst, dom


def test_captions_state_only_what_the_semantic_channel_shows(views):
    v, ocls, ocol = views
    cfg = cap_lib.CaptionConfig(max_objects=2)
    facts = cap_lib.view_facts(v, ocls, ocol, cfg)
    rng = random.Random(0)
    named = 0
    verbs = {"walk", "go", "turn", "stop", "head", "enter", "exit", "wait", "proceed", "move"}
    for i, f in enumerate(facts):
        inst, dom = _truth(v.kind[i], v.room[i], v.obj[i], ocls[i], ocol[i], cfg)
        texts = [cap_lib.caption(f, rng, cfg) for _ in range(6)] + [cap_lib.canonical_caption(f, cfg)]
        for t in texts:
            assert not verbs & set(tok_lib.tokenize(t)), t
            objs, rooms = _claims(t)
            named += len(objs)
            for cls, col, pos in objs:
                assert any(c == cls and (col is None or k == col) and (pos is None or p == pos) for c, k, p in inst), \
                    f"view {i}: {t!r} claims ({cls}, {col}, {pos}); visible {inst}"
            assert all(r == dom for r in rooms), f"view {i}: {t!r} names room {rooms}, the view shows {dom}"
        canon_objs, canon_rooms = _claims(texts[-1])  # the canonical caption is complete (up to max_objects)
        assert len(canon_objs) == min(len(inst), cfg.max_objects) and canon_rooms == ([dom] if dom >= 0 else [])
    assert named > 20  # the check is not vacuous


def test_caption_vocabulary_covers_every_caption_and_prompt(views):
    v, ocls, ocol = views
    vocab = cap_lib.caption_vocab()
    texts = [t for row in cap_lib.captions(cap_lib.view_facts(v, ocls, ocol), 0) for t in row]
    texts += [p for ps in cap_lib.all_prompts().values() for p in ps]
    _, _, st = vocab.encode(texts, report=False, return_stats=True)
    assert st.unknown == 0 and st.truncated == 0
    assert cap_lib.phrase(obj=C.OBJECT_INDEX["chair"], colour=C.COLOUR_INDEX["red"], room=C.ROOM_INDEX["kitchen"],
                          position=0) == "a red chair on the left in the kitchen"


# ----------------------------------------------------------------------------- pretraining split


def test_pretraining_houses_are_disjoint_from_every_vln_split(pre):
    pre_lib.check_disjoint(RUN.pretrain)  # seeds against every named benchmark
    tiny = D.build("tiny")
    pre_lib.check_disjoint(RUN.pretrain, [tiny.config], pre.houses, [tiny])
    assert pre_lib.check_disjoint_generated(pre.houses, [D.get_config("tiny")]) == tiny.houses.num_houses
    # the content check can fail: a "dataset" made of the pretraining houses themselves
    clone = types.SimpleNamespace(config=types.SimpleNamespace(name="clone"), houses=pre.houses,
                                  house_split=np.array(["train"] * pre.houses.num_houses))
    with pytest.raises(pre_lib.SplitOverlapError, match="floor plan"):
        pre_lib.check_disjoint(RUN.pretrain, [], pre.houses, [clone])
    assert set(pre.part) == {"train", "heldout"}


# ----------------------------------------------------------------------------- model and training


def test_encoder_shapes_dtypes_and_one_compile(trained):
    p = PC.seed_params(trained.state, 0)
    model = clip_lib.DualEncoder(trained.mcfg)
    img = jax.jit(chex.assert_max_traces(lambda q, x: model.apply({"params": q}, x, method="encode_image"), n=1))
    txt = jax.jit(chex.assert_max_traces(lambda q, t: model.apply({"params": q}, t, method="encode_text"), n=1))
    pix = jnp.asarray(trained.pairs.pixels[:6]).reshape(2, 3, *trained.pairs.pixels.shape[1:])
    for _ in range(2):
        zi = img(p, pix)
        zt = txt(p, jnp.asarray(trained.pairs.tokens[:5, 0]))
    chex.assert_shape(zi, (2, 3, RUN.embed_dim))
    chex.assert_shape(zt, (5, RUN.embed_dim))
    chex.assert_type([zi, zt], jnp.float32)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(zi), axis=-1), 1.0, rtol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(zt), axis=-1), 1.0, rtol=1e-5)
    # padding does not change a caption's embedding (masked attention and pooling)
    t = np.asarray(trained.pairs.tokens[:1, 0])
    longer = np.concatenate([t, np.zeros((1, 5), t.dtype)], 1)
    np.testing.assert_allclose(np.asarray(model.apply({"params": p}, jnp.asarray(longer), method="encode_text")),
                               np.asarray(zt[:1]), atol=1e-5)


def test_loss_falls_on_a_tiny_run_and_the_step_compiles_once(trained, pre):
    losses = trained.losses
    chex.assert_shape(losses, (RUN.seeds, RUN.steps))
    first, last = losses[:, :10].mean(1), losses[:, -10:].mean(1)
    assert np.all(last < first - 0.3), (first, last)
    # seeds differ (vmapped seeds are independent runs)
    assert not np.allclose(losses[0], losses[1])
    _, chunk = PC.make_fns(trained.mcfg, RUN, trained.pairs)  # the jitted chunk the run used (cached)
    assert chunk._cache_size() == 1  # RUN.steps / RUN.log_every = 4 calls, one compile
    ev, ev_facts = PC.render_pairs(pre.houses, pre.ids("heldout"), RUN, trained.vocab, seed=1)
    m = PC.evaluate(trained.mcfg, PC.seed_params(trained.state, 0), ev, ev_facts, trained.vocab, limit=48)
    for k in ("text_to_view", "view_to_text"):
        assert 0.0 <= m[k]["chance_top1"] <= m[k]["chance_top5"] <= 1.0
        assert 0.0 <= m[k]["top1"] <= m[k]["top5"] <= 1.0
    assert m["views"] == 48


def test_topk_hits_and_chance_by_hand():
    sim = np.array([[0.9, 0.1, 0.5], [0.2, 0.3, 0.1]])
    match = np.array([[False, False, True], [True, False, False]])
    hits, chance = PC.topk_hits(sim, match, ks=(1, 2))
    assert hits == {1: 0.0, 2: 1.0}  # both queries' correct item ranks second
    np.testing.assert_allclose([chance[1], chance[2]], [1 / 3, 2 / 3])


def test_view_table_matches_the_environment_pixels_and_text_embedding(trained, pre):
    run = RUN
    enc = PC.load_encoder(trained.workdir, seed_index=1)
    assert enc.vocab == trained.vocab and enc.dim == run.embed_dim
    chex.assert_trees_all_close(enc.params, PC.seed_params(trained.state, 1))  # the checkpoint is the trained seed
    hs = pre.houses.index(np.array([0]))
    vm = np.zeros_like(np.asarray(hs.vp_mask))
    vm[0, :2] = True  # two viewpoints keep the test small; the rest count as padding
    hs = hs.replace(vp_mask=vm)
    table = enc.view_table(hs, chunk=32)
    chex.assert_shape(table, (1, hs.max_viewpoints, C.NUM_VIEWS, run.embed_dim))
    assert np.all(table[0, 2:] == 0)
    np.testing.assert_allclose(np.linalg.norm(table[0, :2], axis=-1), 1.0, rtol=1e-5)
    pix = feat_lib.pixels(hs, jnp.zeros(3, jnp.int32), jnp.array([0, 1, 1]), jnp.array([0, 13, 35]), enc.render)
    direct = np.asarray(enc.image_fn()(enc.params, pix))
    np.testing.assert_allclose(table[0, [0, 1, 1], [0, 13, 35]], direct, atol=1e-5)
    cached = PC.cached_view_tables(trained.workdir, hs, "one-house", progress=False)  # both seeds, stored
    chex.assert_shape(cached, (run.seeds,) + table.shape)
    np.testing.assert_allclose(cached[1], table, atol=2e-3)  # float16 storage
    assert len(list((trained.workdir / "tables").glob("one-house-*.npz"))) == 1
    np.testing.assert_array_equal(PC.cached_view_tables(trained.workdir, hs, "one-house"), cached)  # read back
    z = np.asarray(enc.embed_text(["a red chair on the left in the kitchen", "the hallway"]))
    chex.assert_shape(z, (2, run.embed_dim))
    m = enc.translate(trained.vocab)
    assert m[trained.vocab.index["hallway"]] == enc.vocab.index["hallway"] and m[0] == 0



def test_cli_rejects_bad_overrides_naming_the_key(capsys):
    assert exp.main(["stepz=5", "--workdir", "/tmp/never_clip", "--no-progress"]) == 2
    assert "stepz" in capsys.readouterr().err
    assert exp.main(["steps=0"]) == 2
    assert "steps must be >= 1" in capsys.readouterr().err
    run = PC.apply_overrides(PC.ClipRunConfig(), ["tiny=1", "steps=7", "cnn_channels=4,8"])
    assert run.steps == 7 and run.cnn_channels == (4, 8) and run.resolution == PC.TINY["resolution"]


# ----------------------------------------------------------------------------- the locked-image variant (image=cnn)


def test_frozen_view_cnn_image_side(pre):
    """image=cnn: the image side reads the view CNN's 512-d features (rendered at the CNN's own camera) through an MLP;
    the view tables of such an encoder are its image side applied to a houses' cnn feature table."""
    from vlnjax.env.perception import cnn_features as cnn_lib

    run = PC.apply_overrides(RUN, ["image=cnn", "appearance=v2"])
    assert run.render == cnn_lib.CnnConfig().render_config() and run.model(50, 16).image_input == 512
    with pytest.raises(PC.configs_lib.ConfigError, match="image"):
        PC.apply_overrides(RUN, ["image=resnet"])
    mcfg = run.model(50, 16)
    model = clip_lib.DualEncoder(mcfg)
    params = model.init(jax.random.PRNGKey(0), jnp.zeros((2, 512)), jnp.ones((2, 16), jnp.int32))["params"]
    enc = PC.ClipEncoder(mcfg, params, run.vocab(), run.render, "cnn")
    hs = pre.houses.index(np.array([0]))
    vm = np.asarray(hs.vp_mask)
    feats = np.random.default_rng(0).random(vm.shape + (C.NUM_VIEWS, 512)).astype(np.float16)
    table = enc.view_table(hs, feats, chunk=64)
    z = np.asarray(enc.image_fn()(params, jnp.asarray(feats[vm], jnp.float32)))
    np.testing.assert_allclose(table[vm], z, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(table[vm], axis=-1), 1.0, rtol=1e-4)
    assert not table[~vm].any()
    with pytest.raises(ValueError, match="does not match"):
        enc.view_table(hs, feats[:, :1])


def test_cnn_pairs_are_the_feature_table_of_those_views(pre):
    """image=cnn pretraining pairs carry, for each sampled view, the very feature the benchmark's ``features="cnn"``
    table holds for that (house, viewpoint, view): same camera, same CNN, same weights."""
    from vlnjax.env.perception import cnn_features as cnn_lib

    run = PC.apply_overrides(RUN, ["image=cnn", "appearance=v2"])
    house, node, view = PC.sample_views(pre.houses, pre.ids("train"), 2, seed=1)
    house, node, view = house[:3], node[:3], view[:3]
    facts, feats = PC._cnn_views(pre.houses, house, node, view, run, progress=False, chunk=2)
    assert feats.shape == (3, 512) and feats.dtype == np.float16 and len(facts) == 3
    params = cnn_lib.load_params(cnn_lib.CnnConfig())
    want = np.asarray(cnn_lib.panorama_features(pre.houses, params, house, node))[np.arange(3), view]
    np.testing.assert_allclose(feats.astype(np.float32), want, rtol=2e-2, atol=2e-2)
