"""Pragmatic inference (Fried et al. 2018): the neural speaker reranks the follower's beam-search routes.

For every episode, beam search with the follower (``decode.beam_search``) leaves the W best finished routes r_w
with their follower score log P_F(r_w | instruction): the search's own ranking score, the summed log pi of the
route's actions divided by n_actions ** length_penalty (``beam``'s ``score``; the plain sum with length_penalty 0:
without a penalty a summed log-probability prefers routes that stop early). The neural speaker scores
log P_S(instruction | r_w) (``neural_speaker``: the route walked in the environment, the instruction's tokens
teacher-forced, summed); the chosen route maximises

    lambda * log P_S(instruction | r_w) + (1 - lambda) * log P_F(r_w | instruction)      over the valid w

(lambda = 0: exactly the ``beam`` decoder's choice with the same width and length penalty).
``TL_explored`` is the beam's: the search's walk, then to the chosen route's end.

    fn = make_candidates_fn(policy, env, speaker_model, beam_width=8)       jitted, the follower seeds in turn
    cands = decode_candidates(fn, params, speaker_params, world, arrays, 256, seeds)   host arrays of a split
    traj, traj_len, explored = rerank(cands, lam, world, arrays.episodes)   any lambda, no new search

``experiments.eval --decode pragmatic speaker=RUN speaker_weight=0.5 beam_width=8`` runs it as a decoder (the
``pragmatic`` this module registers in ``decode.DECODERS``); ``experiments.speaker_follower`` tunes lambda on val_seen.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env import api
from vlnjax.env.constants import ANGLE_FEATURE_SIZE
from vlnjax.train import decode as decode_lib
from vlnjax.train import evaluate as eval_lib
from vlnjax.train import neural_speaker


def speaker_env(env, speaker_model):
    """The follower's environment observing what the speaker reads."""
    return dataclasses.replace(env, observe=tuple(dict.fromkeys(env.observe + speaker_model.cfg.required_obs())))


def route_scores(speaker_model, speaker_params, env, world, episodes, pool: decode_lib.BeamPool, tokens):
    """[B, W] log P_S(instruction | route) of every pool route (NEG for empty slots)."""
    b, w, n = pool.traj.shape
    rep = lambda x: jnp.repeat(x, w, axis=0)  # noqa: E731
    route, _ = neural_speaker.walk(env, world, jax.tree_util.tree_map(rep, episodes), pool.traj.reshape(b * w, n),
                                   pool.traj_len.reshape(b * w))
    logp = neural_speaker.token_logprobs(speaker_model, speaker_params, route, rep(tokens)).sum(-1).reshape(b, w)
    return jnp.where(pool.valid, logp, decode_lib.NEG)


def rerank_index(speaker_logp, follower_logp, valid, lam: float):
    """[B] index of the valid entry maximising lam * speaker + (1 - lam) * follower."""
    score = lam * speaker_logp + (1.0 - lam) * follower_logp
    return jnp.argmax(jnp.where(valid, score, -jnp.inf), -1)


def make_candidates_fn(policy, env, speaker_model, beam_width: int = 8, length_penalty: float = 0.0):
    """Jitted ``(params [S], speaker_params, world, episodes [B], instruction [B], keys [S]) -> (BeamPool [S, ...],
    speaker logp [S, B, W])`` (memoised). The seeds run one after another (``lax.map``): the speaker's inputs for
    B W routes are large (every step's 36-view panorama), so a vmap over seeds would multiply the memory by S."""
    senv = speaker_env(env, speaker_model)

    def build():
        search = decode_lib.beam_search(policy, env, beam_width, 0.0, True, length_penalty)

        def one(params, sparams, world, episodes, instruction, key):
            pool = search(params, world, episodes, instruction, key)
            return pool, route_scores(speaker_model, sparams, senv, world, episodes, pool, instruction.tokens)

        def run(params, sparams, world, episodes, instruction, keys):
            return jax.lax.map(lambda pk: one(pk[0], sparams, world, episodes, instruction, pk[1]), (params, keys))

        return jax.jit(run)

    return eval_lib.memo(("pragmatic", repr(policy), repr(env), repr(speaker_model.cfg), beam_width,
                          float(length_penalty)), build)


def decode_candidates(fn, params, speaker_params, world, arrays, batch_size: int, seeds=(0,)) -> dict:
    """Every row of a split through ``fn`` in padded batches: host arrays {traj [S, M, W, T + 1], traj_len,
    follower [S, M, W] (log P_F: the beam's score), speaker [S, M, W] (log P_S), valid [S, M, W], explored [S, M],
    pos [S, M]}."""
    m = arrays.size
    b = min(batch_size, m)
    keys = eval_lib.seed_keys(seeds)
    parts = []
    for i in range(-(-m // b)):
        idx = jnp.asarray(np.minimum(np.arange(i * b, (i + 1) * b), m - 1))
        ep = jax.tree_util.tree_map(lambda x: x[idx], arrays.episodes)
        pool, sp = fn(params, speaker_params, world, ep, api.Instruction(tokens=arrays.tokens[idx]),
                      jax.vmap(lambda k: jax.random.fold_in(k, i))(keys))
        parts.append(jax.device_get(dict(traj=pool.traj, traj_len=pool.traj_len, follower=pool.rank, speaker=sp,
                                         valid=pool.valid, explored=pool.explored, pos=pool.pos)))
    return {k: np.concatenate([p[k] for p in parts], 1)[:, :m] for k in parts[0]}


def rerank(cands: dict, lam: float, world, episodes):
    """(traj [S, M, T + 1], traj_len [S, M], TL_explored [S, M]) of the routes chosen with weight ``lam``."""
    idx = np.asarray(rerank_index(cands["speaker"], cands["follower"], cands["valid"], float(lam)))
    traj = np.take_along_axis(cands["traj"], idx[..., None, None], 2)[:, :, 0]
    traj_len = np.take_along_axis(cands["traj_len"], idx[..., None], 2)[..., 0]
    final = np.take_along_axis(traj, (traj_len - 1)[..., None], 2)[..., 0]
    dist = np.asarray(world.houses.dist)
    house = np.asarray(episodes.house)[None]
    explored = cands["explored"] + dist[house, cands["pos"], final]
    return traj.astype(np.int32), traj_len.astype(np.int32), explored


def load_speaker(path, vocab_size: int | None = None, seed_index: int = 0):
    """(model, params of one seed) of a trained neural speaker run (workdir or checkpoint); ``vocab_size``: the
    follower's, which the speaker's must equal (the instruction token ids are shared)."""
    from vlnjax.train import train as train_lib  # the run loader (heavy: imported when a speaker is loaded)

    cfg, data, fns, agent_cfg, state, meta = train_lib.load_run(path)
    if not neural_speaker.is_speaker(cfg):
        raise ValueError(f"{path}: not a neural speaker run (its config trains model={cfg.model!r}; train one with "
                         f"python -m experiments.train --config speaker)")
    if vocab_size is not None and agent_cfg.vocab_size != vocab_size:
        raise ValueError(f"{path}: the speaker's vocabulary has {agent_cfg.vocab_size} words, the follower's "
                         f"{vocab_size}: train both on the same benchmark")
    if not 0 <= seed_index < cfg.num_seeds:
        raise ValueError(f"{path}: speaker seed index {seed_index} out of range ({cfg.num_seeds} seed(s))")
    return fns.model, jax.tree_util.tree_map(lambda x: x[seed_index], state.params)


@decode_lib.register("pragmatic")
def decoder(policy, env, speaker: str = "", speaker_weight: float = 0.5, beam_width: int = 8,
            length_penalty: float = 0.0, speaker_seed: int = 0):
    """The ``pragmatic`` decoder (Fried et al. 2018): beam search (``decode.beam_search``, width
    ``beam_width``, ``length_penalty``), then the W finished routes reranked by
    ``speaker_weight * log P_speaker(instruction | route) + (1 - speaker_weight) * log P_follower(route | instruction)``
    (the follower's term: the beam's score, log pi / n ** length_penalty; speaker_weight 0 = ``beam``) with the neural
    speaker of the run ``speaker`` (a workdir or checkpoint of ``--config speaker`` on the same benchmark; seed
    ``speaker_seed``). extras: ``logprob``, ``speaker_logprob`` and ``TL_explored`` (the beam's walk, then to the
    chosen route's end)."""
    decode_lib._need_panoramic("pragmatic", env)
    if not speaker:
        raise ValueError("pragmatic decoding needs speaker=<a neural speaker run: workdir or checkpoint>")
    if not isinstance(speaker_weight, (int, float)) or not 0.0 <= speaker_weight <= 1.0:
        raise ValueError(f"pragmatic decoding: speaker_weight must be in [0, 1], got {speaker_weight!r}")
    inner = getattr(policy, "fns", None)
    model, sparams = load_speaker(speaker, inner.model.cfg.vocab_size if inner is not None else None, speaker_seed)
    senv = speaker_env(env, model)
    search = decode_lib.beam_search(policy, env, beam_width, 0.0, True, length_penalty)

    want = int(sparams["act_proj"]["kernel"].shape[0]) - ANGLE_FEATURE_SIZE  # the speaker's view-feature size

    def decode(params, world, episodes, instruction, key):
        if world.features.shape[-1] != want:
            raise ValueError(f"pragmatic decoding: the speaker {speaker} reads {want}-channel view features, the "
                             f"follower's data have {world.features.shape[-1]}: train both on the same benchmark "
                             f"and features setting")
        pool = search(params, world, episodes, instruction, key)
        sp = route_scores(model, sparams, senv, world, episodes, pool, instruction.tokens)
        idx = rerank_index(sp, pool.rank, pool.valid, float(speaker_weight))
        traj, traj_len, explored = decode_lib.choose(world, episodes, pool, idx)
        pick = lambda x: jnp.take_along_axis(x, idx[:, None], 1)[:, 0]  # noqa: E731
        return traj, traj_len, {"logprob": pick(pool.logprob), "speaker_logprob": pick(sp), "TL_explored": explored}

    return decode
