"""Decoding strategies for evaluation, by name: ``DECODERS[name](policy, env, **options) -> decode``.

``decode(params, world, episodes [B], instruction [B], key) -> (traj [B, T + 1] int32, traj_len [B] int32, extras)``
is a jittable function of one policy's params (the evaluator vmaps it over seeds); ``extras`` is a dict of
per-episode [B] float32 side results (may be empty). The trajectory follows the rollout convention
(``vlnjax.env.rollout``): entry 0 the start, then the node after each action, repeating the final node after the end,
``traj_len`` by ``api.trajectory_length``. Greedy and progress inference run through the one rollout; beam search
keeps W hypotheses per episode and steps them with the same ``env.step`` / ``policy.act`` / ``policy.commit``.
Add a strategy with::

    @register("mine")
    def mine(policy, env, width: int = 4):     # keyword options with typed defaults
        def decode(params, world, episodes, instruction, key): ...
        return decode

``parse_options(name, ["beam_width=8"])`` turns ``key=value`` strings into typed options (the CLIs use it).

    greedy    the policy's own action at every step (a learned agent's argmax, dropout off: the standard R2R
              single-run setting; a baseline's rule).
              extras: ``logprob`` (sum of log pi of the actions taken); with a room head ``room_correct`` /
              ``room_known`` (steps whose viewpoint has a known room, and those the head got right).
    beam      beam search over the graph (panoramic), see ``beam``. extras: ``score``, ``logprob``,
              ``TL_explored``.
    progress  progress inference: greedy, stepping back when the progress monitor drops, see ``progress``.
              extras: ``backtracks``.
    pragmatic beam search, the finished routes reranked with a neural speaker; registered by
              ``vlnjax.train.pragmatic`` when it is imported (it loads the speaker run through the trainer, which
              imports this module). extras: ``logprob``, ``speaker_logprob``, ``TL_explored``.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import typing
from typing import Any, Callable, Sequence

import flax.struct as struct
import jax
import jax.numpy as jnp

from vlnjax.env import api
from vlnjax.env import rollout as rollout_lib
from vlnjax.train import configs, losses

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
    """``{option: (type, default)}`` of a registered decoder (its keyword arguments after ``env``)."""
    if name not in DECODERS:
        raise ValueError(f"unknown decoder {name!r}; registered: {', '.join(DECODERS)}")
    make = DECODERS[name]
    hints = typing.get_type_hints(make)
    params = list(inspect.signature(make).parameters.values())[2:]
    return {p.name: (hints.get(p.name, str), p.default) for p in params}


def parse_options(name: str, items: Sequence[str]) -> dict:
    """``["beam_width=8", "progress_weight=0.5"]`` -> typed keyword options of decoder ``name``."""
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


def make_decoder(name: str, policy, env, **options):
    known = decoder_options(name)
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise ValueError(f"decoder {name!r} has no option(s) {unknown} (options: {', '.join(known) or 'none'})")
    return DECODERS[name](policy, env, **options)


def _need_panoramic(name, env):
    if env.action_space != "panoramic":
        raise ValueError(f"{name} decoding moves between viewpoints of the graph: it needs the panoramic action "
                         f"space, got {env.action_space!r}")


# ----------------------------------------------------------------------------- greedy


def rollout_extras(ro) -> dict:
    """Per-episode [B] summaries of a rollout's records: ``logprob`` of the actions taken (learned policies), the
    room head's ``room_correct`` / ``room_known`` steps, and any other per-step float extra summed over the live
    steps (e.g. progress inference's ``backtracks``)."""
    ex, out = ro.extras, {}
    if "logits" in ex:
        logp = -losses.cross_entropy(ex["logits"], ro.action)
        out["logprob"] = jnp.where(ro.live, logp, 0.0).sum(0)
    if "room_logits" in ex and "room_target" in ro.labels:
        known = ro.live & (ro.labels["room_target"] >= 0)
        right = known & (jnp.argmax(ex["room_logits"], -1) == ro.labels["room_target"])
        out["room_correct"] = right.sum(0).astype(jnp.float32)
        out["room_known"] = known.sum(0).astype(jnp.float32)
    for name in ("backtracks",):
        if name in ex:
            out[name] = jnp.where(ro.live, ex[name], 0.0).sum(0).astype(jnp.float32)
    return out


@register("greedy")
def greedy(policy, env):
    rcfg = rollout_lib.RolloutConfig(mode="policy")

    def decode(params, world, episodes, instruction, key):
        ro = rollout_lib.rollout(env, world, policy, params, episodes, instruction, key, rcfg)
        return ro.traj, ro.traj_len, rollout_extras(ro)

    return decode


# ----------------------------------------------------------------------------- beam search


@register("beam")
def beam(policy, env, beam_width: int = 4, progress_weight: float = 0.0, keep_greedy: bool = True,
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
    search = beam_search(policy, env, beam_width, progress_weight, keep_greedy, length_penalty)

    def decode(params, world, episodes, instruction, key):
        pool = search(params, world, episodes, instruction, key)
        best = jnp.argmax(pool.rank, 1)
        traj, traj_len, explored = choose(world, episodes, pool, best)
        pick = lambda x: jnp.take_along_axis(x, best[:, None], 1)[:, 0]  # noqa: E731
        extras = {"score": pick(pool.rank), "logprob": pick(pool.logprob), "TL_explored": explored}
        return traj, traj_len, extras

    return decode


@struct.dataclass
class BeamPool:
    """The W best finished paths of each of B episodes after beam search (``beam_search``)."""

    traj: Any  # [B, W, T + 1] int32 (rollout convention)
    traj_len: Any  # [B, W] int32
    rank: Any  # [B, W] search score (NEG: an empty slot)
    logprob: Any  # [B, W] summed log-probability of the path's actions (NEG: empty)
    explored: Any  # [B] metres the search walked (before walking to the chosen path's end)
    pos: Any  # [B] int32 the viewpoint the search ended at

    @property
    def valid(self):
        return self.rank > NEG / 2


def choose(world, episodes, pool: BeamPool, index):
    """(traj [B, T + 1], traj_len [B], TL_explored [B]) of pool entry ``index [B]``: the search's walk plus the walk
    from where it ended to that path's final viewpoint (``beam``'s TL_explored)."""
    traj = jnp.take_along_axis(pool.traj, index[:, None, None], 1)[:, 0]
    traj_len = jnp.take_along_axis(pool.traj_len, index[:, None], 1)[:, 0]
    final = jnp.take_along_axis(traj, (traj_len - 1)[:, None], 1)[:, 0]
    explored = pool.explored + world.houses.dist[episodes.house, pool.pos, final]
    return traj, traj_len, explored


def beam_search(policy, env, beam_width: int = 4, progress_weight: float = 0.0, keep_greedy: bool = True,
                length_penalty: float = 0.0):
    """The search of the ``beam`` decoder (see there): ``search(params, world, episodes, instruction, key) ->
    BeamPool``, every episode's W best finished paths (pragmatic inference reranks them). Jittable."""
    _need_panoramic("beam", env)
    if not isinstance(beam_width, int) or isinstance(beam_width, bool) or beam_width < 1:
        raise ValueError(f"beam decoding: beam_width must be a positive int, got {beam_width!r}")
    if not isinstance(progress_weight, (int, float)) or not math.isfinite(progress_weight) or progress_weight < 0:
        raise ValueError(f"beam decoding: progress_weight must be a finite number >= 0, got {progress_weight!r}")
    if not isinstance(length_penalty, (int, float)) or not math.isfinite(length_penalty) or length_penalty < 0:
        raise ValueError(f"beam decoding: length_penalty must be a finite number >= 0, got {length_penalty!r}")
    W = beam_width
    lam = float(progress_weight)
    alpha = float(length_penalty)

    def search(params, world, episodes, instruction, key):
        houses = world.houses
        b = episodes.house.shape[0]
        t_max = env.max_steps
        a_n = houses.max_neighbours + 1
        stop = a_n - 1
        rep = lambda x: jnp.repeat(x, W, axis=0)  # noqa: E731  row b * W + w = beam w of episode b
        k_init, k_steps = jax.random.split(key)
        obs1, _ = env.reset(world, episodes, key)
        ctx, carry0 = policy.init(params, k_init, instruction, obs1)
        ctx, carry0 = jax.tree_util.tree_map(rep, ctx), jax.tree_util.tree_map(rep, carry0)
        obs0, env0 = env.reset(world, jax.tree_util.tree_map(rep, episodes), key)
        first = jnp.broadcast_to(jnp.arange(W) == 0, (b, W))
        traj0 = jnp.broadcast_to(env0.node.reshape(b, W)[..., None], (b, W, t_max + 1))
        rows = jnp.arange(b)[:, None]
        house = episodes.house
        dist = lambda x, y: houses.dist[house[:, None], x, y]  # noqa: E731  [B, W] geodesic metres
        take = lambda x, i: jnp.take_along_axis(x, i, 1)  # noqa: E731
        init = dict(
            env=env0, obs=obs0, carry=carry0,
            score=jnp.where(first, 0.0, NEG), alive=first, greedy=first & keep_greedy, traj=traj0,
            pool_rank=jnp.full((b, W), NEG), pool_logp=jnp.full((b, W), NEG), pool_traj=traj0,
            pool_len=jnp.ones((b, W), jnp.int32),
            pos=episodes.start.astype(jnp.int32), explored=jnp.zeros((b,), jnp.float32), done=jnp.zeros((b,), bool),
        )

        def body(c, t):
            state, obs = c["env"], c["obs"]
            _, new_carry, out = policy.act(params, ctx, c["carry"], obs, jax.random.fold_in(k_steps, t))
            logits = out["logits"]
            logp = jnp.where(obs.action_mask, jax.nn.log_softmax(logits, -1), NEG).reshape(b, W, a_n)
            if lam > 0:
                if "progress" not in out:
                    raise ValueError("beam decoding with progress_weight > 0 needs a model with a progress monitor "
                                     "(its policy's extras have no 'progress')")
                prog = out["progress"].reshape(b, W)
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
            p_env, p_obs, p_carry = gather(state), gather(obs), gather(new_carry)
            p_traj = jnp.take_along_axis(c["traj"], parent[..., None], 1)
            act = jnp.where(moves, action, stop).reshape(-1)
            n_obs, n_env, _, _, _ = env.step(world, p_env, act, key)
            n_carry = policy.commit(params, ctx, p_carry, p_obs, act)
            p_node, n_node = p_env.node.reshape(b, W), n_env.node.reshape(b, W)
            n_traj = jnp.where(jnp.arange(t_max + 1) >= t + 1, n_node[..., None], p_traj)
            forced = moves & n_env.done.reshape(b, W)  # used its max_steps actions
            n_alive = moves & ~forced
            # finished paths -> the pool (the W best finished so far)
            fin = valid & (is_stop | forced)
            fin_traj = jnp.where(is_stop[..., None], p_traj, n_traj)
            fin_len = api.trajectory_length(n_env).reshape(b, W)  # a STOP adds no entry, a forced end does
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
                env=n_env, obs=n_obs, carry=n_carry, score=jnp.where(n_alive, sel_logp, NEG), alive=n_alive,
                greedy=is_g & n_alive, traj=n_traj, pool_rank=pool_rank, pool_logp=pool_logp, pool_traj=pool_traj,
                pool_len=pool_len, pos=pos, explored=c["explored"] + walk, done=done,
            )
            return new, None

        c, _ = jax.lax.scan(body, init, jnp.arange(t_max))
        return BeamPool(traj=c["pool_traj"].astype(jnp.int32), traj_len=c["pool_len"].astype(jnp.int32),
                        rank=c["pool_rank"], logprob=c["pool_logp"], explored=c["explored"], pos=c["pos"])

    return search


# ----------------------------------------------------------------------------- progress inference


@dataclasses.dataclass(frozen=True)
class ProgressInference:
    """Progress inference (Ma et al. 2019, SMNA / Regretful agent) as a policy wrapping a learned one: greedy, but
    it steps back when the progress monitor says the last move was a mistake.

    At each step the inner policy scores the current viewpoint x_t; p_t is its progress estimate there. If the last
    action was a forward move from x_{t-1} and ``p_{t-1} - p_t > threshold``, the action is the move back to x_{t-1}
    (a real move: it spends a step, appears in the trajectory and counts in TL; the agent arrives facing the way it
    walked, as the simulator leaves it). Back at x_{t-1} the agent "undoes" the regretted move in its own memory: its
    recurrent carry (state and previous-action feature) is restored to what it had when it took that move there, and
    the regretted action is banned (with every other action already regretted there), so its next decision is the
    best remaining one. A move back is never regretted itself (one level of back-tracking); a forward move from the
    restored viewpoint can be regretted again. With ``threshold = inf`` this is exactly greedy decoding. A regret with
    no edge back (one-way graphs) is ignored. extras: ``backtracks`` (1 at a step that moves back).
    """

    inner: Any
    threshold: float = 0.1
    privileged = False

    def init(self, params, key, instruction, obs):
        ctx, carry = self.inner.init(params, key, instruction, obs)
        b, a_n = obs.action_mask.shape
        no, none = jnp.zeros((b,), bool), jnp.zeros((b, a_n), bool)
        mine = dict(prev_prog=jnp.zeros((b,), jnp.float32), last_fwd=no, prev_node=obs.node, banned=none,
                    snap=carry, snap_banned=none, before=carry, regret=no)
        return ctx, (carry, mine)

    def act(self, params, context, carry, obs, key):
        inner_carry, m = carry
        _, new_inner, extras = self.inner.act(params, context, inner_carry, obs, key)
        if "progress" not in extras:
            raise ValueError("progress decoding needs a model with a progress monitor (SMNA): its policy's extras "
                             "have no 'progress'")
        choice = jnp.argmax(jnp.where(m["banned"], -jnp.inf, extras["logits"]), -1).astype(jnp.int32)
        p = extras["progress"]
        back = (obs.cand_node == m["prev_node"][:, None]) & obs.cand_mask
        regret = m["last_fwd"] & back.any(-1) & (m["prev_prog"] - p > self.threshold)
        action = jnp.where(regret, jnp.argmax(back, -1).astype(jnp.int32), choice)
        m = dict(m, regret=regret, before=inner_carry, prev_prog=p)
        return action, (new_inner, m), dict(extras, backtracks=regret.astype(jnp.float32))

    def commit(self, params, context, carry, obs, action):
        new_inner, m = carry
        stop = obs.action_mask.shape[-1] - 1
        regret = m["regret"]
        fwd = ~regret & (action < stop)
        committed = self.inner.commit(params, context, new_inner, obs, action)
        chosen = jax.nn.one_hot(action, stop + 1, dtype=bool)
        mine = dict(
            prev_prog=m["prev_prog"], last_fwd=fwd,
            prev_node=jnp.where(fwd, obs.node, m["prev_node"]),
            banned=jnp.where(regret[:, None], m["snap_banned"], m["banned"] & ~fwd[:, None]),
            snap=api.freeze(fwd, m["before"], m["snap"]),
            snap_banned=jnp.where(fwd[:, None], m["banned"] | chosen, m["snap_banned"]),
            before=m["before"], regret=regret,
        )
        return api.freeze(regret, m["snap"], committed), mine


@register("progress")
def progress(policy, env, threshold: float = 0.1):
    """Progress inference (``ProgressInference``) through the one rollout. Needs a progress monitor (SMNA) and
    panoramic actions. extras: ``backtracks`` (moves back taken)."""
    _need_panoramic("progress", env)
    if not isinstance(threshold, (int, float)) or math.isnan(threshold):
        raise ValueError(f"progress decoding: threshold must be a number (inf = never step back), got {threshold!r}")
    wrapped = ProgressInference(policy, float(threshold))
    rcfg = rollout_lib.RolloutConfig(mode="policy")

    def decode(params, world, episodes, instruction, key):
        ro = rollout_lib.rollout(env, world, wrapped, params, episodes, instruction, key, rcfg)
        ex = rollout_extras(ro)
        return ro.traj, ro.traj_len, {"backtracks": ex["backtracks"]}

    return decode
