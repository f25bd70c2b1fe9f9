"""Decoding strategies for evaluation, by name: ``DECODERS[name](fns, agent_cfg, env_cfg, **options) -> decode``.

``decode(params, tables, episodes [B], tokens [B, L], key) -> (traj [B, T + 1] int32, traj_len [B] int32, extras)``
is a jittable function of one model's params (the evaluator vmaps it over seeds); ``extras`` is a dict of per-episode
[B] float32 side results (may be empty; a decoder may also return just ``(traj, traj_len)``). The trajectory follows
the rollout convention: entry 0 the start, then the node after each action, repeating the final node after the end;
``traj_len`` = start + one entry per action other than STOP. Add a strategy with::

    @register("mine")
    def mine(fns, agent_cfg, env_cfg, width: int = 4):     # keyword options with typed defaults
        def decode(params, tables, episodes, tokens, key): ...
        return decode

``parse_options(name, ["beam_width=8"])`` turns ``key=value`` strings into typed options (the CLIs use it).

    greedy    the policy's argmax at every step, dropout off (the standard R2R single-run setting).
              extras: ``logprob`` (sum of log pi of the actions taken); with a room head ``room_correct`` /
              ``room_known`` (steps whose viewpoint has a known room, and those the head got right).
    beam      beam search over the graph (panoramic), see ``beam``. extras: ``score``, ``logprob``,
              ``TL_explored``.
    progress  progress inference: greedy, stepping back when the progress monitor drops, see ``progress``.
              extras: ``backtracks``.
"""

from __future__ import annotations

import inspect
import math
import typing
from typing import Callable, Sequence

import jax
import jax.numpy as jnp

from vlnjax.env.graph_nav import nav
from vlnjax.models import base as mbase
from vlnjax.train import losses
from vlnjax.train import rollout as rollout_lib

DECODERS: dict[str, Callable] = {}
NEG = -1e30  # score of an empty beam / pool slot (finite, so sums and differences never make NaN)


def register(name: str):
    def deco(make):
        if name in DECODERS:
            raise ValueError(f"decoder {name!r} is already registered")
        DECODERS[name] = make
        return make

    return deco


def decoder_options(name: str) -> dict:
    """``{option: (type, default)}`` of a registered decoder (its keyword arguments after ``env_cfg``)."""
    if name not in DECODERS:
        raise ValueError(f"unknown decoder {name!r}; registered: {', '.join(DECODERS)}")
    make = DECODERS[name]
    hints = typing.get_type_hints(make)
    params = list(inspect.signature(make).parameters.values())[3:]
    return {p.name: (hints.get(p.name, str), p.default) for p in params}


def parse_options(name: str, items: Sequence[str]) -> dict:
    """``["beam_width=8", "progress_weight=0.5"]`` -> typed keyword options of decoder ``name``."""
    from vlnjax.train import configs

    known = decoder_options(name)
    out = {}
    for item in items or ():
        if "=" not in item:
            raise ValueError(f"decode option {item!r}: expected key=value (options of {name!r}: "
                             f"{', '.join(known) or 'none'})")
        k, v = (s.strip() for s in item.split("=", 1))
        if k not in known:
            raise ValueError(f"decoder {name!r} has no option {k!r}{configs._suggest(k, known)} "
                             f"(options: {', '.join(f'{o}={d[1]!r}' for o, d in known.items()) or 'none'})")
        out[k] = configs.parse_value(v, known[k][0], f"decode option {k}={v}")
    return out


def make_decoder(name: str, fns, agent_cfg, env_cfg, **options):
    known = decoder_options(name)
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise ValueError(f"decoder {name!r} has no option(s) {unknown} (options: {', '.join(known) or 'none'})")
    return DECODERS[name](fns, agent_cfg, env_cfg, **options)


def _select(mask, new, old):
    """tree_map(where(mask, new, old)) with ``mask`` [B] broadcast over each leaf's trailing dims."""

    def sel(n, o):
        return jnp.where(mask.reshape(mask.shape + (1,) * (n.ndim - mask.ndim)), n, o)

    return jax.tree_util.tree_map(sel, new, old)


def _need_panoramic(name, agent_cfg, env_cfg):
    space = getattr(agent_cfg, "action_space", env_cfg.action_space)
    if space != "panoramic" or env_cfg.action_space != "panoramic":
        raise ValueError(f"{name} decoding moves between viewpoints of the graph: it needs the panoramic action "
                         f"space, got {space!r}")


# ----------------------------------------------------------------------------- greedy


@register("greedy")
def greedy(fns, agent_cfg, env_cfg):
    rcfg = rollout_lib.RolloutConfig(mode="argmax", train=False)

    def decode(params, tables, episodes, tokens, key):
        ro = rollout_lib.rollout(fns, params, tables, episodes, tokens, key, agent_cfg=agent_cfg, env_cfg=env_cfg,
                                 cfg=rcfg)
        logp = -losses.cross_entropy(ro.logits, ro.action)
        extras = {"logprob": jnp.where(ro.live, logp, 0.0).sum(0)}
        if ro.room_logits is not None:
            known = ro.live & (ro.room_target >= 0)
            right = known & (jnp.argmax(ro.room_logits, -1) == ro.room_target)
            extras["room_correct"] = right.sum(0).astype(jnp.float32)
            extras["room_known"] = known.sum(0).astype(jnp.float32)
        return ro.traj, ro.traj_len, extras

    return decode


# ----------------------------------------------------------------------------- beam search


@register("beam")
def beam(fns, agent_cfg, env_cfg, beam_width: int = 4, progress_weight: float = 0.0, keep_greedy: bool = True,
         length_penalty: float = 0.0):
    """Beam search over the viewpoint graph (panoramic action space), batched and jittable.

    Every episode keeps ``W = beam_width`` partial paths; each carries its own recurrent carry, previous-action
    feature and env state (the [B, W] beams are flattened into the batch of one model step). At step t every live
    beam w proposes its K + 1 expansions with summed log-probability ``s_w + log pi(a)`` (invalid slots excluded);
    the top W of the W (K + 1) expansions, ranked by ``logprob sum + progress_weight * p_w`` (``p_w`` the progress
    monitor's estimate at the beam's current viewpoint, SMNA; 0 = plain beam search), are kept:

    * a STOP expansion finishes its path (score: logprob sum + progress_weight * progress at the stop viewpoint);
    * a move extends its parent by one graph edge; a beam that has used ``max_steps`` actions is finished too (its
      progress term is the one of the viewpoint it left, the last the model scored);
    * finished paths go to a pool of the W best finished (kept with their score, never pushed out by live beams).

    ``length_penalty`` alpha > 0 ranks finished paths by ``logprob sum / n ** alpha + progress term`` (n = actions
    taken, STOP included): a summed log-probability only falls with every step, so without it the search prefers
    paths that stop early. Live beams at one step all have the same length, so their ranking is unchanged.

    An episode's search ends when no beam is live or no live beam can still beat the best finished path (a live
    score can only fall, by log-probabilities, except for the progress term, bounded by ``progress_weight * 1``;
    with a length penalty a live sum s can at best finish as s / (max_steps + 1) ** alpha);
    after that nothing of it moves. The result is the pool's best path.

    ``keep_greedy`` (default): the greedy path is never pruned (if the argmax expansion of the beam that holds the
    greedy prefix is not among the top W it replaces the W-th), so the best finished score is >= the greedy path's
    score (with ``progress_weight = 0`` exactly the greedy decoder's log-probability); without it, plain beam search
    can prune the greedy prefix and end below it. ``beam_width=1`` is exactly greedy decoding.

    extras (per episode): ``score`` (the search score of the result), ``logprob`` (its log-probability) and
    ``TL_explored``, the path length the search costs under the R2R beam-search convention that a single agent
    physically visits every expanded viewpoint: at each step the agent walks, in rank order, to each kept move's
    parent viewpoint (geodesic from where it stands) and along the move's edge to the new viewpoint; STOP
    expansions cost nothing (the agent has already stood there); at the end it walks to the chosen path's final
    viewpoint. So ``TL_explored >= TL`` of the chosen path (its edges are all walked), with equality for W = 1.
    The returned ``traj`` is the chosen path only (what the metrics and results files score).
    """
    _need_panoramic("beam", agent_cfg, env_cfg)
    if not isinstance(beam_width, int) or isinstance(beam_width, bool) or beam_width < 1:
        raise ValueError(f"beam decoding: beam_width must be a positive int, got {beam_width!r}")
    if not isinstance(progress_weight, (int, float)) or not math.isfinite(progress_weight) or progress_weight < 0:
        raise ValueError(f"beam decoding: progress_weight must be a finite number >= 0, got {progress_weight!r}")
    if not isinstance(length_penalty, (int, float)) or not math.isfinite(length_penalty) or length_penalty < 0:
        raise ValueError(f"beam decoding: length_penalty must be a finite number >= 0, got {length_penalty!r}")
    W = beam_width
    lam = float(progress_weight)
    alpha = float(length_penalty)

    def decode(params, tables, episodes, tokens, key):
        houses, features = tables.houses, tables.features
        b = tokens.shape[0]
        t_max = env_cfg.max_steps
        a_n = houses.max_neighbours + 1
        stop = a_n - 1
        rep = lambda x: jnp.repeat(x, W, axis=0)  # noqa: E731  row b * W + w = beam w of episode b
        ctx, carry0 = fns.encode(params, tokens)
        ctx, carry0 = jax.tree_util.tree_map(rep, ctx), jax.tree_util.tree_map(rep, carry0)
        env0 = nav.reset(houses, jax.tree_util.tree_map(rep, episodes))
        paf0 = fns.start_feature(params, mbase.observe(houses, features, env0, agent_cfg))
        first = jnp.broadcast_to(jnp.arange(W) == 0, (b, W))
        traj0 = jnp.broadcast_to(env0.node.reshape(b, W)[..., None], (b, W, t_max + 1))
        rows = jnp.arange(b)[:, None]
        house = episodes.house
        dist = lambda x, y: houses.dist[house[:, None], x, y]  # noqa: E731  [B, W] geodesic metres
        take = lambda x, i: jnp.take_along_axis(x, i, 1)  # noqa: E731
        init = dict(
            env=env0, carry=carry0, paf=paf0,
            score=jnp.where(first, 0.0, NEG), alive=first, greedy=first & keep_greedy, traj=traj0,
            pool_rank=jnp.full((b, W), NEG), pool_logp=jnp.full((b, W), NEG), pool_traj=traj0,
            pool_len=jnp.ones((b, W), jnp.int32),
            pos=episodes.start.astype(jnp.int32), explored=jnp.zeros((b,), jnp.float32), done=jnp.zeros((b,), bool),
        )

        def body(c, t):
            env = c["env"]
            obs = mbase.observe(houses, features, env, agent_cfg)
            new_carry, out = fns.step(params, c["carry"], ctx, obs, c["paf"])
            logits = out.logits.astype(jnp.float32)
            amask = nav.action_mask(houses, env, env_cfg)
            logp = jnp.where(amask, jax.nn.log_softmax(logits, -1), NEG).reshape(b, W, a_n)
            if lam > 0:
                if out.progress is None:
                    raise ValueError("beam decoding with progress_weight > 0 needs a model with a progress monitor "
                                     "(StepOut.progress is None)")
                prog = out.progress.astype(jnp.float32).reshape(b, W)
            else:
                prog = jnp.zeros((b, W), jnp.float32)
            live = c["alive"] & ~c["done"][:, None]
            cand = jnp.where(live[..., None] & (logp > NEG / 2), c["score"][..., None] + logp, NEG)
            rank = jnp.where(cand > NEG / 2, cand + lam * prog[..., None], NEG).reshape(b, W * a_n)
            _, idx = jax.lax.top_k(rank, W)
            if keep_greedy:
                g_w = jnp.argmax(c["greedy"], -1)
                has_g = (c["greedy"] & live).any(-1)
                g_a = jnp.argmax(take(logits.reshape(b, W, a_n), g_w[:, None, None])[:, 0], -1)
                g_idx = (g_w * a_n + g_a).astype(idx.dtype)
                missing = has_g & ~(idx == g_idx[:, None]).any(-1)
                idx = idx.at[:, W - 1].set(jnp.where(missing, g_idx, idx[:, W - 1]))
                is_g = has_g[:, None] & (idx == g_idx[:, None])
            else:
                is_g = jnp.zeros((b, W), bool)
            parent, action = idx // a_n, (idx % a_n).astype(jnp.int32)
            sel_logp = take(cand.reshape(b, W * a_n), idx)
            sel_rank = take(rank, idx)
            valid = sel_logp > NEG / 2
            is_stop = action == stop
            moves = valid & ~is_stop
            pflat = (rows * W + parent).reshape(-1)
            gather = lambda tree: jax.tree_util.tree_map(lambda x: x[pflat], tree)  # noqa: E731
            p_env, p_obs, p_carry = gather(env), gather(obs), gather(new_carry)
            p_traj = jnp.take_along_axis(c["traj"], parent[..., None], 1)
            act = jnp.where(moves, action, stop).reshape(-1)
            n_env = nav.step(houses, p_env, act, env_cfg)
            n_paf = fns.action_feature(params, p_obs, act)
            p_node, n_node = p_env.node.reshape(b, W), n_env.node.reshape(b, W)
            n_traj = jnp.where(jnp.arange(t_max + 1) >= t + 1, n_node[..., None], p_traj)
            forced = moves & n_env.done.reshape(b, W)  # used its max_steps actions
            n_alive = moves & ~forced
            # finished paths -> the pool (the W best finished so far)
            fin = valid & (is_stop | forced)
            fin_traj = jnp.where(is_stop[..., None], p_traj, n_traj)
            fin_len = jnp.where(is_stop, p_env.t.reshape(b, W), n_env.t.reshape(b, W)) + 1
            fin_rank = sel_rank  # sel_rank - sel_logp: the progress term
            if alpha > 0:
                fin_rank = sel_rank - sel_logp + sel_logp / fin_len.astype(jnp.float32) ** alpha
            all_rank = jnp.concatenate([c["pool_rank"], jnp.where(fin, fin_rank, NEG)], 1)
            _, keep = jax.lax.top_k(all_rank, W)
            pool_rank = take(all_rank, keep)
            pool_logp = take(jnp.concatenate([c["pool_logp"], sel_logp], 1), keep)
            pool_len = take(jnp.concatenate([c["pool_len"], fin_len], 1), keep)
            pool_traj = jnp.take_along_axis(jnp.concatenate([c["pool_traj"], fin_traj], 1), keep[..., None], 1)
            # the physical walk over this step's moves, in rank order
            order = jnp.argsort(~moves, axis=1, stable=True)
            mv, par, ch = take(moves, order), take(p_node, order), take(n_node, order)
            prev = jnp.concatenate([c["pos"][:, None], ch[:, :-1]], 1)
            walk = jnp.where(mv, dist(prev, par) + dist(par, ch), 0.0).sum(1)
            n_mv = mv.sum(1)
            last = take(ch, jnp.maximum(n_mv - 1, 0)[:, None])[:, 0]
            pos = jnp.where(n_mv > 0, last, c["pos"])
            # can a live beam still beat the best finished path?
            bound = jnp.where(n_alive, sel_logp / float(t_max + 1) ** alpha + lam, NEG).max(1)
            done = c["done"] | ~n_alive.any(1) | (pool_rank.max(1) >= bound)
            new = dict(
                env=n_env, carry=p_carry, paf=n_paf, score=jnp.where(n_alive, sel_logp, NEG), alive=n_alive,
                greedy=is_g & n_alive, traj=n_traj, pool_rank=pool_rank, pool_logp=pool_logp, pool_traj=pool_traj,
                pool_len=pool_len, pos=pos, explored=c["explored"] + walk, done=done,
            )
            return new, None

        c, _ = jax.lax.scan(body, init, jnp.arange(t_max))
        best = jnp.argmax(c["pool_rank"], 1)[:, None]
        traj = jnp.take_along_axis(c["pool_traj"], best[..., None], 1)[:, 0]
        traj_len = take(c["pool_len"], best)[:, 0]
        final = jnp.take_along_axis(traj, (traj_len - 1)[:, None], 1)
        explored = c["explored"] + dist(c["pos"][:, None], final)[:, 0]
        extras = {"score": take(c["pool_rank"], best)[:, 0], "logprob": take(c["pool_logp"], best)[:, 0],
                  "TL_explored": explored}
        return traj.astype(jnp.int32), traj_len.astype(jnp.int32), extras

    return decode


# ----------------------------------------------------------------------------- progress inference


@register("progress")
def progress(fns, agent_cfg, env_cfg, threshold: float = 0.1):
    """Progress inference (Ma et al. 2019, SMNA / Regretful agent): greedy decoding that steps back when the
    progress monitor says the last move was a mistake.

    At each step the model scores the current viewpoint x_t; p_t is its progress estimate there. If the last
    action was a forward move from x_{t-1} and ``p_{t-1} - p_t > threshold``, the action at this step is the move
    back to x_{t-1} (it is a real move: it spends a step, appears in the trajectory and counts in TL). Back at
    x_{t-1} the agent "undoes" the regretted move: the recurrent carry, previous-action feature and heading are
    restored to those it had when it took that move there, and the regretted action is banned (with every other
    action already regretted there), so its next decision is the best remaining one. A move back is never regretted
    itself (one level of back-tracking); a forward move from the restored viewpoint can be regretted again. With
    ``threshold = inf`` this is exactly greedy decoding. Needs a progress monitor (SMNA) and panoramic actions; a
    regret with no edge back (one-way graphs) is ignored.

    extras: ``backtracks`` (moves back taken).
    """
    _need_panoramic("progress", agent_cfg, env_cfg)
    if not isinstance(threshold, (int, float)) or math.isnan(threshold):
        raise ValueError(f"progress decoding: threshold must be a number (inf = never step back), got {threshold!r}")
    thr = float(threshold)

    def decode(params, tables, episodes, tokens, key):
        houses, features = tables.houses, tables.features
        b = tokens.shape[0]
        a_n = houses.max_neighbours + 1
        stop = a_n - 1
        env0 = nav.reset(houses, episodes)
        ctx, carry0 = fns.encode(params, tokens)
        paf0 = fns.start_feature(params, mbase.observe(houses, features, env0, agent_cfg))
        no = jnp.zeros((b,), bool)
        init = dict(env=env0, carry=carry0, paf=paf0, prev_prog=jnp.zeros((b,), jnp.float32), last_fwd=no,
                    prev_node=env0.node, banned=jnp.zeros((b, a_n), bool), snap_carry=carry0, snap_paf=paf0,
                    snap_heading=env0.heading, snap_elev=env0.elevation, snap_banned=jnp.zeros((b, a_n), bool),
                    backtracks=jnp.zeros((b,), jnp.float32))

        def body(c, _):
            env = c["env"]
            obs = mbase.observe(houses, features, env, agent_cfg)
            new_carry, out = fns.step(params, c["carry"], ctx, obs, c["paf"])
            if out.progress is None:
                raise ValueError("progress decoding needs a model with a progress monitor (SMNA); StepOut.progress "
                                 "is None")
            logits = out.logits.astype(jnp.float32)
            choice = jnp.argmax(jnp.where(c["banned"], -jnp.inf, logits), -1).astype(jnp.int32)
            p = out.progress.astype(jnp.float32)
            live = ~env.done
            back = (houses.nbr[env.house, env.node] == c["prev_node"][:, None]) & houses.nbr_mask[env.house, env.node]
            regret = live & c["last_fwd"] & back.any(-1) & (c["prev_prog"] - p > thr)
            action = jnp.where(regret, jnp.argmax(back, -1).astype(jnp.int32), choice)
            n_env = nav.step(houses, env, action, env_cfg)
            n_env = n_env.replace(heading=jnp.where(regret, c["snap_heading"], n_env.heading),
                                  elevation=jnp.where(regret, c["snap_elev"], n_env.elevation))
            fwd = live & ~regret & (action < stop)
            n_paf = fns.action_feature(params, obs, action)
            chosen = jax.nn.one_hot(action, a_n, dtype=bool)
            new = dict(
                env=n_env,
                carry=_select(regret, c["snap_carry"], _select(live, new_carry, c["carry"])),
                paf=_select(regret, c["snap_paf"], _select(live, n_paf, c["paf"])),
                prev_prog=jnp.where(live, p, c["prev_prog"]),
                last_fwd=jnp.where(live, fwd, c["last_fwd"]),
                prev_node=jnp.where(fwd, env.node, c["prev_node"]),
                banned=jnp.where(regret[:, None], c["snap_banned"], c["banned"] & ~fwd[:, None]),
                snap_carry=_select(fwd, c["carry"], c["snap_carry"]),
                snap_paf=_select(fwd, c["paf"], c["snap_paf"]),
                snap_heading=jnp.where(fwd, env.heading, c["snap_heading"]),
                snap_elev=jnp.where(fwd, env.elevation, c["snap_elev"]),
                snap_banned=jnp.where(fwd[:, None], c["banned"] | chosen, c["snap_banned"]),
                backtracks=c["backtracks"] + regret,
            )
            return new, n_env.node

        c, nodes = jax.lax.scan(body, init, None, length=env_cfg.max_steps)
        final = c["env"]
        traj = jnp.concatenate([env0.node[None], nodes], 0).T
        traj_len = final.t - final.stopped.astype(jnp.int32) + 1
        return traj, traj_len, {"backtracks": c["backtracks"]}

    return decode
