"""The one evaluator: any policy (learned, baseline, tier 1 / 3) on a split, per instruction, official metrics.

    res = evaluate(policy, params, env, data, "val_unseen", decode="greedy", seeds=(0, 1, 2))   # EvalResult

``make_eval_fn(policy, env, decode="greedy", **options)`` -> jitted ``(params [S] or None, world, episodes [B],
instruction [B], keys [S]) -> (traj [S, B, T + 1], traj_len [S, B], extras {name: [S, B]})``, vmapped over seeds
(``options``: the decoder's, see ``vlnjax.train.decode``; memoised, so each (policy, env, decoder, options) compiles
once per process). ``evaluate_split`` runs it over a split in batches (the last one padded, so it compiles once; the
key of batch i and seed s is ``fold_in(PRNGKey(s), i)``), scores every seed with ``vlnjax.env.metrics`` (episodes
with an unknown goal masked out), keeps the trajectories and the decoder's extras, and adds their summaries to the
per-seed metrics (``summarize_extras``: ``room_acc`` = room-head accuracy over steps at viewpoints of known room,
when the decoder reports it; other extras such as beam search's ``TL_explored`` as means over the scored episodes);
``write_results`` turns one seed's trajectories into the leaderboard JSON with ``r2r.trajectories_to_results`` +
``r2r.write_results``, which ``r2r.score_results`` / ``experiments.r2r_eval`` score to the same numbers (beam
search: the chosen path only). Learned policies carry a leading seed axis on ``params``; a non-learned policy
(``params=None``) gets its seeds from the keys alone.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping

import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env import api, r2r
from vlnjax.env import metrics as metrics_lib
from vlnjax.train import decode as decode_lib

def metrics_json(per_split: Mapping[str, Mapping[str, float]]) -> dict:
    """JSON-safe copy of per-split metrics (NaN -> null, ints kept); ``vlnjax.report.tables`` re-exports it."""

    def clean(v):
        if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
            return int(v)
        v = float(v)
        return v if math.isfinite(v) else None

    return {s: {k: clean(v) for k, v in d.items()} for s, d in per_split.items()}


_PROGRAMS: dict = {}
_MAX_PROGRAMS = 32


def memo(key, build):
    """A process-wide cache of built (jitted) programs by a hashable key, so that runs in one process (a sweep, a
    resume, the tests) trace and compile each program once."""
    if key not in _PROGRAMS:
        while len(_PROGRAMS) >= _MAX_PROGRAMS:
            _PROGRAMS.pop(next(iter(_PROGRAMS)))
        _PROGRAMS[key] = build()
    return _PROGRAMS[key]


@dataclasses.dataclass
class EvalResult:
    split: str
    per_seed: list  # [S] metrics.summarize dicts (rates as fractions, + "episodes")
    mean: dict  # mean over seeds
    traj: np.ndarray  # [S, M, T + 1]
    traj_len: np.ndarray  # [S, M]
    per_episode: dict  # {metric: [S, M]}
    extras: dict = dataclasses.field(default_factory=dict)  # the decoder's per-episode extras {name: [S, M]}


def make_eval_fn(policy, env, decode: str = "greedy", learned: bool = True, **options):
    """The jitted, seed-vmapped decoder (memoised by policy, environment, decoder and options)."""

    def build():
        dec = decode_lib.make_decoder(decode, policy, env, **options)

        def run(params, world, episodes, instruction, key):
            return tuple(dec(params, world, episodes, instruction, key))

        return jax.jit(jax.vmap(run, in_axes=(0 if learned else None, None, None, None, 0)))

    return memo(("eval", repr(policy), repr(env), decode, learned, tuple(sorted(options.items()))), build)


def seed_keys(seeds):
    return jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])


def decode_split(eval_fn, params, world, arrays, batch_size: int, seeds=(0,), return_extras: bool = False):
    """Trajectories of every row of a split: (traj [S, M, T + 1], traj_len [S, M]) NumPy, and with
    ``return_extras`` the decoder's extras {name: [S, M]} as a third element."""
    m = arrays.size
    b = min(batch_size, m)
    n_batches = -(-m // b)
    keys = seed_keys(seeds)
    trajs, lens, extras = [], [], []
    for i in range(n_batches):
        idx = np.arange(i * b, (i + 1) * b)
        idx = np.where(idx < m, idx, m - 1)  # pad the last batch with the last row (dropped below)
        idx = jnp.asarray(idx)
        ep = jax.tree_util.tree_map(lambda x: x[idx], arrays.episodes)
        slots = None if arrays.slots is None else jax.tree_util.tree_map(lambda x: x[idx], arrays.slots)
        instruction = api.Instruction(tokens=arrays.tokens[idx], slots=slots)
        out = eval_fn(params, world, ep, instruction, jax.vmap(lambda k: jax.random.fold_in(k, i))(keys))
        trajs.append(out[0])
        lens.append(out[1])
        extras.append(out[2] if len(out) > 2 else {})
    traj = np.concatenate(jax.device_get(trajs), 1)[:, :m]
    traj_len = np.concatenate(jax.device_get(lens), 1)[:, :m]
    if not return_extras:
        return traj, traj_len
    extras = jax.device_get(extras)
    ex = {k: np.concatenate([e[k] for e in extras], 1)[:, :m] for k in extras[0]}
    return traj, traj_len, ex


def summarize_extras(extras: dict, mask=None) -> list[dict]:
    """Per-seed summaries of a decoder's extras {name: [S, M]}: ``room_acc`` = sum(room_correct) / sum(room_known)
    (over every row: room labels do not need the goal), the rest as means over the rows of ``mask`` (the scored
    episodes)."""
    if not extras:
        return []
    s = next(iter(extras.values())).shape[0]
    sel = None if mask is None else np.asarray(mask, bool)
    out = []
    for k in range(s):
        d = {}
        for name, v in extras.items():
            if name in ("room_correct", "room_known"):
                continue
            x = np.asarray(v[k], np.float64)
            x = x if sel is None else x[sel]
            d[name] = float(x.mean()) if x.size else float("nan")
        if "room_correct" in extras and "room_known" in extras:
            known = float(np.asarray(extras["room_known"][k], np.float64).sum())
            d["room_acc"] = float(np.asarray(extras["room_correct"][k], np.float64).sum()) / known if known else \
                float("nan")
        out.append(d)
    return out


def score(data, split: str, traj, traj_len, houses=None) -> tuple[list, dict]:
    """Per-seed metrics.summarize of [S, M] trajectories (unknown goals masked) and per-episode metrics [S, M].

    ``houses``: the device copy (``world.houses``) to avoid re-uploading ``data.houses`` for every seed."""
    s = data.split(split)
    houses = data.houses if houses is None else houses
    per_seed, per_ep = [], {}
    for k in range(traj.shape[0]):
        m = metrics_lib.batch_metrics(houses, s.episodes, traj[k], traj_len[k])
        m = {n: np.asarray(v) for n, v in m.items()}
        for n, v in m.items():
            per_ep.setdefault(n, []).append(v)
        per_seed.append(metrics_lib.summarize(m, mask=s.goal_known))
    return per_seed, {n: np.stack(v) for n, v in per_ep.items()}


def mean_over_seeds(per_seed: list) -> dict:
    keys = per_seed[0].keys()
    return {k: float(np.mean([d[k] for d in per_seed])) for k in keys}


def evaluate_split(eval_fn, params, world, data, arrays, split: str, batch_size: int, seeds=(0,)) -> EvalResult:
    traj, traj_len, extras = decode_split(eval_fn, params, world, arrays, batch_size, seeds, return_extras=True)
    per_seed, per_ep = score(data, split, traj, traj_len, world.houses)
    for d, e in zip(per_seed, summarize_extras(extras, data.split(split).goal_known)):
        d.update(e)
    mean = mean_over_seeds(per_seed)
    mean["episodes"] = per_seed[0]["episodes"]
    return EvalResult(split=split, per_seed=per_seed, mean=mean, traj=traj, traj_len=traj_len, per_episode=per_ep,
                      extras=extras)


def results_of(data, split: str, traj, traj_len) -> dict:
    """One model's [M, T + 1] trajectories -> ``{instr_id: [(viewpoint_id, heading, elevation), ...]}``."""
    s = data.split(split)
    return r2r.trajectories_to_results(data.houses, data.scans, s.episodes, s.instr_ids, traj, traj_len)


def write_results(path, data, split: str, traj, traj_len) -> list[dict]:
    return r2r.write_results(path, results_of(data, split, traj, traj_len))


def score_results_file(path, data, split: str):
    """Score a results file exactly as ``experiments.r2r_eval`` (``r2r.score_results``) -> (per_split, report)."""
    return r2r.score_results(str(path), [data.split(split).tasks], data.houses, data.scans)


def evaluate(policy, params, env, data, split: str, decode: str = "greedy", seeds=(0,), batch_size: int = 256,
             world=None, blank_vision: bool = False, blank_language: bool = False, **options) -> EvalResult:
    """Evaluate ``policy`` on one split of ``data`` (a NavData) per instruction. ``params``: a leading seed axis [S]
    for learned policies (``seeds`` then only label them), None for a non-learned policy (``seeds`` = its random
    seeds). ``world``: the device tables (default ``data.world(blank_vision)``)."""
    learned = params is not None
    if learned:
        s = jax.tree_util.tree_leaves(params)[0].shape[0]
        seeds = tuple(seeds) if len(tuple(seeds)) == s else tuple(range(s))
    eval_fn = make_eval_fn(policy, env, decode, learned=learned, **options)
    world = data.world(blank_vision) if world is None else world
    arrays = data.arrays(split, blank_language)
    return evaluate_split(eval_fn, params, world, data, arrays, split, batch_size, seeds)
