"""Training, decoding and evaluating the neural speaker (``vlnjax.models.neural_speaker``; Fried et al. 2018).

Routes become the follower's inputs by walking them in the environment (``walk``: the one rollout with a
``RouteWalker`` policy, so the speaker sees exactly what the follower sees there). Then:

    token_logprobs(model, params, route, tokens)  [B, L] log P(w_j | w_<j, route) of each target token (teacher
                                                  forcing; 0 at padding); its sum is log P_speaker(instruction | route)
    generate(model, params, route, key, sample)   jitted greedy or sampled decoding: lax.scan over ``decode_len``
                                                  words from <bos>; <pad>/<unk>/<bos> are never produced, <eos> not
                                                  first; a sequence ends at its first <eos> (forced at the last
                                                  position), <pad> after
    make_loss(cfg, fns, env)                      the trainer's loss for ``model=speaker`` (``train.make_update``):
                                                  mean cross-entropy over the real tokens of the reference route's
                                                  instruction (teacher forcing)
    evaluate_split(...)                           greedy instructions for a split's paths, scored per seed with
                                                  corpus BLEU against the path's reference instructions
                                                  (``bleu.corpus_bleu``) and ``bleu.instruction_stats``
    landmark_visibility(...)                      share of the named objects that are visible on the route

The training loop (``train.train_and_evaluate``) runs the speaker like any model: ``--config speaker``, the same
workdir layout, Orbax checkpoints, resume; its evaluations report BLEU-4 (best checkpoint by BLEU-4 on
``select_split``, val_seen by default) and write ``results/<split>_speaker.json``, an R2R task file of the generated
instructions (one per path).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env import api, r2r
from vlnjax.env import rollout as rollout_lib
from vlnjax.env.language import bleu as bleu_lib
from vlnjax.env.language import speaker as template_speaker
from vlnjax.env.language import tokenizer as tok_lib
from vlnjax.env.perception import visibility
from vlnjax.env.world.types import take
from vlnjax.models.neural_speaker import RouteObs
from vlnjax.train import evaluate as eval_lib
from vlnjax.train import losses

MODEL = "speaker"  # the registry name
BEST_METRIC = "BLEU4"  # the training loop keeps the checkpoint with the best BLEU-4 on cfg.select_split
NEVER = (tok_lib.PAD_ID, tok_lib.UNK_ID, tok_lib.BOS_ID)  # never generated


def is_speaker(cfg) -> bool:
    return cfg.model == MODEL


# ----------------------------------------------------------------------------- routes -> observations


@dataclasses.dataclass(frozen=True)
class RouteWalker:
    """A policy that walks a given route: its ``params`` are the route ``(nodes [B, N] int32, length [B] int32)``.

    At step t it moves to ``nodes[:, t + 1]`` (the neighbour slot with that viewpoint) and stops after the last
    node; ``extras`` record the speaker's inputs (``RouteObs`` fields) and ``valid`` (False where the next node is
    not a neighbour: the walker stops there).
    """

    privileged = False

    def init(self, params, key, instruction, obs):
        return None, jnp.zeros(obs.node.shape, jnp.int32)

    def act(self, params, context, carry, obs, key):
        nodes, length = params
        t = carry
        k = obs.cand_mask.shape[1]
        nxt = jnp.take_along_axis(nodes, jnp.minimum(t + 1, nodes.shape[1] - 1)[:, None], 1)[:, 0]
        hit = (obs.cand_node == nxt[:, None]) & obs.cand_mask.astype(bool)
        more = t + 1 < length
        move = more & hit.any(-1)
        action = jnp.where(move, jnp.argmax(hit, -1), k).astype(jnp.int32)
        slot = jnp.minimum(action, k - 1)
        pick = lambda x: jnp.take_along_axis(x, slot.reshape((-1,) + (1,) * (x.ndim - 1)), 1)[:, 0]  # noqa: E731
        extras = dict(pano_feat=obs.pano_feat, pano_angle=obs.pano_angle,
                      act_feat=jnp.where(move[:, None], pick(obs.cand_feat), 0).astype(obs.cand_feat.dtype),
                      act_angle=jnp.where(move[:, None], pick(obs.cand_angle), 0.0), valid=move | ~more)
        return action, t, extras

    def commit(self, params, context, carry, obs, action):
        return carry + 1


def walk(env, world, episodes, nodes, length, feature_mask=None):
    """The follower's inputs along routes: ``RouteObs`` with T = N steps (``nodes [B, N]``, ``length [B]``; the
    walk starts at ``nodes[:, 0]`` with the episodes' heading), and ``valid [B]`` (every step was an edge).
    ``feature_mask [B, F]`` multiplies the visual features (environmental dropout). Jittable."""
    n = nodes.shape[1]
    env = dataclasses.replace(env, max_steps=n)
    ep = episodes.replace(start=nodes[:, 0].astype(jnp.int32))
    ro = rollout_lib.rollout(env, world, RouteWalker(), (nodes.astype(jnp.int32), length.astype(jnp.int32)), ep,
                             api.Instruction(jnp.zeros((nodes.shape[0], 1), jnp.int32)), jax.random.PRNGKey(0),
                             rollout_lib.RolloutConfig(mode="policy", labels=False))
    ex = ro.extras
    pano, act = ex["pano_feat"], ex["act_feat"]
    if feature_mask is not None:
        pano = pano * feature_mask[None, :, None, :].astype(pano.dtype)
        act = act * feature_mask[None].astype(act.dtype)
    route = RouteObs(pano_feat=pano, pano_angle=ex["pano_angle"], act_feat=act, act_angle=ex["act_angle"],
                     mask=ro.live)
    return route, (ex["valid"] | ~ro.live).all(0)


# ----------------------------------------------------------------------------- scoring and decoding


def _apply(model, params, method, *args, rng=None):
    kw = {} if rng is None else {"rngs": {"dropout": rng}}
    return model.apply({"params": params}, *args, rng is not None, method=getattr(type(model), method), **kw)


def token_logprobs(model, params, route: RouteObs, tokens, rng=None):
    """[B, L] log-probability of each target token given the previous ones (teacher forcing; inputs <bos>,
    tokens[:, :-1]); 0 at padding. ``rng``: dropout on (training)."""
    k_enc, k_dec = (None, None) if rng is None else jax.random.split(rng)
    ctx, carry = _apply(model, params, "encode", route, rng=k_enc)
    tokens = tokens.astype(jnp.int32)
    inputs = jnp.concatenate([jnp.full_like(tokens[:, :1], tok_lib.BOS_ID), tokens[:, :-1]], 1)

    def body(carry, xs):
        j, word, target = xs
        r = None if k_dec is None else jax.random.fold_in(k_dec, j)
        carry, logits = _apply(model, params, "step", carry, ctx, word, rng=r)
        return carry, -losses.cross_entropy(logits, target)

    steps = jnp.arange(tokens.shape[1])
    _, logp = jax.lax.scan(body, carry, (steps, inputs.T, tokens.T))
    return jnp.where(tokens != tok_lib.PAD_ID, logp.T, 0.0)


def generate(model, params, route: RouteObs, key, sample: bool = False, temperature: float = 1.0,
             length: int | None = None):
    """Decode instructions: (tokens [B, length] int32: at least one token, then <eos>, then <pad>; logprob [B] of
    the tokens produced, <eos> included, under the decoding distribution (the never-produced tokens removed)).
    Greedy (argmax) or sampled from softmax(logits / temperature)."""
    length = int(length or model.cfg.decode_len)
    ctx, carry = _apply(model, params, "encode", route)
    b = route.mask.shape[1]
    never = jnp.zeros((model.cfg.vocab_size,), bool).at[jnp.asarray(NEVER)].set(True)

    def body(c, j):
        carry, word, done, total = c
        carry, logits = _apply(model, params, "step", carry, ctx, word)
        logits = jnp.where(never | ((j == 0) & (jnp.arange(logits.shape[-1]) == tok_lib.EOS_ID)), -1e9, logits)
        logits = jnp.where(j == length - 1, jnp.where(jnp.arange(logits.shape[-1]) == tok_lib.EOS_ID, 0.0, -1e9),
                           logits)  # the last position ends the sequence
        if sample:
            out = jax.random.categorical(jax.random.fold_in(key, j), logits / temperature, -1).astype(jnp.int32)
        else:
            out = jnp.argmax(logits, -1).astype(jnp.int32)
        lp = jax.nn.log_softmax(logits, -1)[jnp.arange(b), out]
        out = jnp.where(done, tok_lib.PAD_ID, out)
        total = total + jnp.where(done, 0.0, lp)
        return (carry, out, done | (out == tok_lib.EOS_ID), total), out

    init = (carry, jnp.full((b,), tok_lib.BOS_ID, jnp.int32), jnp.zeros((b,), bool), jnp.zeros((b,), jnp.float32))
    (_, _, _, total), toks = jax.lax.scan(body, init, jnp.arange(length))
    return toks.T, total


# ----------------------------------------------------------------------------- training


def make_loss(cfg, fns, env):
    """``loss_fn(params, world, ep, tok, k_il, k_rl, rl_on, baseline) -> (loss, (terms, aux))`` as the trainer's:
    the mean cross-entropy of the reference instruction's real tokens given its reference route."""
    model = fns.model

    def loss_fn(params, world, ep, tok, k_il, k_rl, rl_on, baseline):
        tokens = tok.tokens if isinstance(tok, api.Instruction) else tok
        route, _ = walk(env, world, ep, ep.path, ep.path_len)
        logp = token_logprobs(model, params, route, tokens, rng=k_il)
        real = tokens != tok_lib.PAD_ID
        ce = losses.masked_mean(-logp, real)
        aux = {"train_perplexity": jnp.exp(ce), "train_route_len": route.lengths.astype(jnp.float32).mean()}
        return ce, ({"speaker": ce}, aux)

    return loss_fn


# ----------------------------------------------------------------------------- evaluation


@dataclasses.dataclass
class SpeakerEval:
    split: str
    per_seed: list  # [S] {"BLEU4", "BLEU1", ..., "words_mean", "vocabulary", ...}
    mean: dict
    texts: list  # [S][N] generated instruction per path
    paths: Any  # the path-level r2r.R2RTasks the texts describe


def split_paths(data, split: str) -> r2r.R2RTasks:
    """The path-level tasks of a split whose goal is known (the paths a speaker can describe)."""
    tasks = data.split(split).tasks
    keep = np.nonzero(np.asarray(tasks.goal_known))[0]
    return dataclasses.replace(
        tasks, episodes=take(tasks.episodes, keep), instr_ids=[tasks.instr_ids[i] for i in keep],
        instructions=[tasks.instructions[i] for i in keep], scans=[tasks.scans[i] for i in keep],
        path_ids=[tasks.path_ids[i] for i in keep], goal_known=np.asarray(tasks.goal_known)[keep])


def make_describe_fn(model, env, sample: bool = False, temperature: float = 1.0):
    """Jitted ``(params [S], world, episodes [B], keys [S], feature_mask [B, F] or None) -> tokens [S, B, L]``:
    the speaker's instructions for the episodes' reference paths, vmapped over seeds (memoised)."""

    def build():
        def one(params, world, ep, key, fmask):
            route, _ = walk(env, world, ep, ep.path, ep.path_len, fmask)
            return generate(model, params, route, key, sample, temperature)[0]

        return jax.jit(jax.vmap(one, in_axes=(0, None, None, 0, None)))

    return eval_lib.memo(("describe", repr(model.cfg), repr(env), sample, float(temperature)), build)


def describe(model, params, env, world, episodes, vocab, batch_size: int = 256, seeds=(0,), sample: bool = False,
             temperature: float = 1.0, feature_mask=None, progress=None) -> list:
    """[S][N] instruction texts for the reference paths of ``episodes`` (NumPy Episodes [N]); ``feature_mask``
    [N, F] per-episode feature masks (environmental dropout) or None. Batches padded to one shape."""
    fn = make_describe_fn(model, env, sample, temperature)
    n = int(np.asarray(episodes.house).shape[0])
    b = min(batch_size, n)
    keys = eval_lib.seed_keys(seeds)
    out = [[] for _ in seeds]
    starts = range(0, n, b)
    for i in (starts if progress is None else progress(starts)):
        idx = np.minimum(np.arange(i, i + b), n - 1)
        ep = jax.tree_util.tree_map(lambda x: jnp.asarray(np.asarray(x)[idx]), episodes)
        fm = None if feature_mask is None else jnp.asarray(np.asarray(feature_mask)[idx])
        toks = np.asarray(fn(params, world, ep, jax.vmap(lambda k: jax.random.fold_in(k, i))(keys), fm))
        for s in range(len(seeds)):
            out[s] += [vocab.decode(t) for t in toks[s][: min(b, n - i)]]
    return out


def text_scores(texts, references) -> dict:
    """BLEU-1..4 (corpus; BLEU-n from the same counts: BP * geometric mean of p_1..p_n) and the instruction
    statistics of generated ``texts`` against ``references`` (per text, its list of reference texts)."""
    b = bleu_lib.text_bleu(texts, references)
    out = {}
    for n in range(1, 5):
        p = b["precisions"][:n]
        out[f"BLEU{n}"] = b["brevity_penalty"] * float(np.exp(np.mean(np.log(p)))) if min(p) > 0 else 0.0
    out["brevity_penalty"] = b["brevity_penalty"]
    st = bleu_lib.instruction_stats(texts)
    out.update(words_mean=st["words_mean"], vocabulary=float(st["vocabulary"]))
    return out


def evaluate_split(model, params, env, world, data, split: str, batch_size: int = 256, seeds=(0,)) -> SpeakerEval:
    """Greedy instructions for every path of ``split`` (per seed), BLEU and statistics against its references."""
    paths = split_paths(data, split)
    texts = describe(model, params, env, world, paths.episodes, data.vocab, batch_size, seeds)
    per_seed = [text_scores(t, paths.instructions) for t in texts]
    for d in per_seed:
        d["episodes"] = paths.size
    mean = eval_lib.mean_over_seeds(per_seed)
    return SpeakerEval(split=split, per_seed=per_seed, mean=mean, texts=texts, paths=paths)


def write_texts(path, data, paths: r2r.R2RTasks, texts) -> list:
    """The generated instructions as an R2R task file (one instruction per path)."""
    return r2r.write_tasks(path, paths.episodes, data.scans, [[t] for t in texts], path_ids=paths.path_ids)


# ----------------------------------------------------------------------------- landmarks on the route


def named_landmarks(text: str) -> list:
    """(object class, colour or -1) of every object the text names (``speaker.parse``)."""
    return [(o, c) for o, c, _ in template_speaker.parse(text).objects]


def landmark_visibility(houses, paths: r2r.R2RTasks, texts_per_path, resolution: int = 32) -> dict:
    """How many of the objects the instructions name are visible on the route they describe.

    ``texts_per_path[i]``: the instructions (list of str) of path i of ``paths``. A mention (class, colour) is
    visible when some object of that class (and colour, when named) is seen from a viewpoint of the path
    (``visibility.visible_objects``); ``in_house``: such an object exists anywhere in the house.
    Returns {"mentions", "visible", "in_house", "share_visible", "share_in_house", "per_instruction"}.
    """
    ep = paths.episodes
    house = np.asarray(ep.house)
    pairs = sorted({(int(house[i]), int(v)) for i in range(len(house))
                    for v in np.asarray(ep.path[i])[: int(ep.path_len[i])]})
    vis = visibility.visible_objects(houses, [p[0] for p in pairs], [p[1] for p in pairs], resolution) if pairs \
        else np.zeros((0, 0), bool)
    row = {p: k for k, p in enumerate(pairs)}
    cls, col, mask = (np.asarray(houses.obj_class), np.asarray(houses.obj_colour), np.asarray(houses.obj_mask))
    mentions = seen = exist = 0
    for i, texts in enumerate(texts_per_path):
        h = int(house[i])
        on_path = np.zeros(mask.shape[1], bool)
        for v in np.asarray(ep.path[i])[: int(ep.path_len[i])]:
            on_path |= vis[row[(h, int(v))]]
        for text in texts:
            for o, c in named_landmarks(text):
                match = mask[h] & (cls[h] == o) & ((col[h] == c) if c >= 0 else True)
                mentions += 1
                seen += bool((match & on_path).any())
                exist += bool(match.any())
    share = (lambda k: k / mentions if mentions else float("nan"))
    return {"mentions": mentions, "visible": seen, "in_house": exist, "share_visible": share(seen),
            "share_in_house": share(exist),
            "per_instruction": mentions / max(sum(len(t) for t in texts_per_path), 1)}


def report(model, params, env, world, data, splits=("val_seen", "val_unseen"), batch_size: int = 256, seeds=(0,),
           examples: int = 3, resolution: int = 32) -> dict:
    """The neural speaker against the benchmark's reference instructions, per split: ``neural`` (greedy, per seed
    and mean: BLEU-1..4 against all references of the path, words per instruction, vocabulary used, named
    landmarks per instruction and the share visible on the path / present in the house) and ``reference`` (the same
    statistics of the references, BLEU of each path's first reference against the others: the agreement between
    references), and a few ``examples``."""
    def stats(v):  # mean and sample std over seeds
        v = np.asarray(v, np.float64)
        return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0

    out = {}
    for split in splits:
        ev = evaluate_split(model, params, env, world, data, split, batch_size, seeds)
        refs = ev.paths.instructions
        neural = []
        for texts, sc in zip(ev.texts, ev.per_seed):
            lm = landmark_visibility(data.houses, ev.paths, [[t] for t in texts], resolution)
            neural.append(dict(sc, landmarks_per_instruction=lm["per_instruction"], share_visible=lm["share_visible"],
                               share_in_house=lm["share_in_house"]))
        multi = [r for r in refs if len(r) > 1]
        ref = text_scores([r[0] for r in multi], [r[1:] for r in multi]) if multi else {}
        st = bleu_lib.instruction_stats([t for r in refs for t in r])
        lm = landmark_visibility(data.houses, ev.paths, refs, resolution)
        ref.update(words_mean=st["words_mean"], vocabulary=float(st["vocabulary"]),
                   landmarks_per_instruction=lm["per_instruction"], share_visible=lm["share_visible"],
                   share_in_house=lm["share_in_house"])
        mean = {k: {"mean": stats([d[k] for d in neural])[0], "std": stats([d[k] for d in neural])[1],
                    "per_seed": [d[k] for d in neural]} for k in neural[0]}
        out[split] = {"paths": ev.paths.size, "neural": mean, "reference": ref,
                      "examples": [{"path_id": ev.paths.path_ids[i], "neural": ev.texts[0][i], "references": refs[i]}
                                   for i in range(min(examples, ev.paths.size))]}
    return out
