"""Vision-language pretraining of a navigation agent on the pretraining houses, and fine-tuning from it.

Data (``build_data``): houses of ``env.world.pretraining`` (the VLN benchmark's house config and appearance, disjoint
from every VLN split), shortest paths sampled there as the benchmark samples its episodes
(``dataset.sample_episodes``), instructions from the benchmark's speaker (``speaker.generate_instructions``,
``num_instructions`` per path) encoded with the *benchmark's* vocabulary (so the pretrained word ids are the
fine-tuning ones; ``<unk>`` for words it lacks), view features from the benchmark's feature pipeline. Two parts:
``train`` (pretraining) and ``heldout`` (the held-out houses: evaluation only).

For every instruction there are three hard negative paths (``NEG_KINDS``): ``shuffled`` (the path's viewpoints in a
random order, consecutive ones joined by shortest paths: a walk through the same places in the wrong order),
``shortened`` (the path cut 1..n-2 viewpoints before its end) and ``other path`` (another sampled path of the same
house). A path is a walk on the graph: the agent replays it through the one rollout (``agents.policy.ReplayPolicy``,
the next viewpoint's neighbour slot at each step, then STOP), so it sees exactly the observations it will see when
navigating.

Tasks (one batch of B instructions per step; the instruction's tokens masked for MLM in all three):
    MLM   masked language modelling: 15% of the real tokens (``mask_prob``) selected, 80% of those replaced by the
          mask token (``<bos>``, which no instruction contains), 10% by a random word, 10% kept; cross-entropy at
          the selected positions of ``PretrainHeads.mlm`` (word states attending to the positive path's states)
    ITM   instruction-trajectory matching: BCE of ``PretrainHeads.itm`` on the final state of the positive path
          (target 1) and of one negative of a random kind (target 0) (``losses.matching_loss``)
    SAP   single-step action prediction: the agent's own action cross-entropy at every step of the positive path
          (the next viewpoint given the instruction and the history so far)
    L = weight_mlm MLM + weight_itm ITM + weight_sap SAP

Training (``train``): ``seeds`` agents at once (vmapped), ``log_every`` steps per jitted ``lax.scan`` chunk under a
tqdm bar, AdamW with warm-up + cosine decay (``pretrain_clip.make_optimizer``); Orbax checkpoints every
``checkpoint_every`` steps in ``workdir/checkpoints/latest`` (``checkpoint.Checkpoints``) with the run config and the
vocabulary beside them; rerunning resumes from the newest good checkpoint. Evaluation (``evaluate``) every
``eval_every`` steps on the held-out pairs: ITM accuracy per negative kind (balanced: chance 50%), MLM top-1 accuracy
(chance: the most frequent masked word), SAP accuracy (chance: a uniform pick of the valid actions); curves in
``workdir/metrics.jsonl``.

Fine-tuning: ``TrainConfig.init_from = <workdir>``; ``initial_params`` gives the pretrained agent weights of every
fine-tuning seed (seed i <- pretrained seed i mod S), after checking the vocabulary and the model config.
"""

from __future__ import annotations

import dataclasses
import math
import time
import typing
from pathlib import Path
from typing import Any, Sequence

import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from vlnjax import fileio
from vlnjax.agents.policy import FlaxPolicy, ReplayPolicy
from vlnjax.env import api
from vlnjax.env import rollout as rollout_lib
from vlnjax.env.language import speaker as speaker_lib
from vlnjax.env.language.tokenizer import BOS_ID, EOS_ID
from vlnjax.env.world import dataset as dataset_lib
from vlnjax.env.world import graph
from vlnjax.env.world import pretraining as pre_lib
from vlnjax.env.world.types import Episodes, take, to_numpy
from vlnjax.models import vlp
from vlnjax.train import checkpoint as ckpt_lib
from vlnjax.train import configs as configs_lib
from vlnjax.train import data as data_lib
from vlnjax.train import evaluate as eval_lib
from vlnjax.train import logger as logger_lib
from vlnjax.train import losses
from vlnjax.train import pretrain_clip as PC
from vlnjax.train import setup as setup_lib

RUN_FILE = "pretrain_run.json"
NEG_KINDS = ("shuffled", "shortened", "other path")
MASK_ID = BOS_ID  # the mask token: instructions never contain <bos>
FIRST_WORD = EOS_ID + 1  # ids below are <pad> <unk> <bos> <eos>
# fields a resumed run may change
RESUME_FREE = ("name", "steps", "log_every", "checkpoint_every", "eval_every")


@dataclasses.dataclass(frozen=True)
class VLNPretrainConfig(PC.RunConfigJSON):
    """A pretraining run (``key=value`` overridable; keys that are not fields here go to the fine-tuning
    ``TrainConfig``: ``dataset=small``, ``model.hidden=128``, ...)."""

    name: str = "pretrain_vln"
    config: str = "vlnbert"  # the named fine-tuning config (model, dataset, episode length)
    overrides: tuple = ()  # its overrides
    seeds: int = 5  # agents pretrained at once (vmapped); seed s uses PRNGKey(seed + s)
    seed: int = 0
    house_seed: int = 0  # PretrainConfig.seed of the pretraining houses
    train_houses: int = 24
    heldout_houses: int = 6
    paths_per_house: int = 60
    heldout_paths_per_house: int = 20
    steps: int = 2000
    batch: int = 64
    lr: float = 3e-4
    warmup: int = 100
    weight_decay: float = 0.01
    log_every: int = 50
    checkpoint_every: int = 500
    eval_every: int = 250
    mask_prob: float = 0.15
    weight_mlm: float = 1.0
    weight_itm: float = 1.0
    weight_sap: float = 1.0

    def __post_init__(self):
        for k in ("seeds", "train_houses", "heldout_houses", "paths_per_house", "heldout_paths_per_house", "steps",
                  "batch", "log_every", "checkpoint_every", "eval_every"):
            v = getattr(self, k)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise configs_lib.ConfigError(f"VLNPretrainConfig.{k} must be a positive int, got {v!r}")
        if not self.lr > 0 or self.warmup < 0 or self.weight_decay < 0:
            raise configs_lib.ConfigError(f"VLNPretrainConfig: lr > 0, warmup >= 0, weight_decay >= 0 (got {self.lr}, "
                                          f"{self.warmup}, {self.weight_decay})")
        if not 0.0 < self.mask_prob < 1.0:
            raise configs_lib.ConfigError(f"VLNPretrainConfig.mask_prob must be in (0, 1), got {self.mask_prob}")
        for k in ("weight_mlm", "weight_itm", "weight_sap"):
            if not getattr(self, k) >= 0:
                raise configs_lib.ConfigError(f"VLNPretrainConfig.{k} must be >= 0, got {getattr(self, k)}")

    def train_config(self) -> configs_lib.TrainConfig:
        return configs_lib.get_config(self.config, list(self.overrides))


# a smoke scale: the tiny benchmark and model
TINY = dict(config="vlnbert_tiny", seeds=2, train_houses=2, heldout_houses=1, paths_per_house=8,
            heldout_paths_per_house=4, steps=8, batch=8, log_every=4, checkpoint_every=4, eval_every=8, warmup=2,
            lr=1e-3)


def apply_overrides(run: VLNPretrainConfig, overrides: Sequence[str]) -> VLNPretrainConfig:
    """``key=value`` strings: fields of ``VLNPretrainConfig`` (``tiny=1`` first applies ``TINY``); every other key is
    a fine-tuning ``TrainConfig`` override (checked against it). Errors name the key."""
    hints = typing.get_type_hints(VLNPretrainConfig)
    kw, train_ov = {}, list(run.overrides)
    for ov in overrides:
        if "=" not in ov:
            raise configs_lib.ConfigError(f"override {ov!r}: expected key=value (e.g. steps=500 or model.hidden=128)")
        k, v = (s.strip() for s in ov.split("=", 1))
        if k == "tiny":
            if configs_lib.parse_value(v, bool, f"override {ov}"):
                run = dataclasses.replace(run, **TINY)
        elif k in hints and k != "overrides":
            kw[k] = configs_lib.parse_value(v, hints[k], f"override {ov}")
        else:
            train_ov.append(f"{k}={v}")
    run = dataclasses.replace(run, **kw, overrides=tuple(train_ov))
    run.train_config()  # validates the fine-tuning overrides (names the bad key)
    return run


# ----------------------------------------------------------------------------- data


@struct.dataclass
class Pairs:
    """N instructions with their path and one negative path of each kind (device or NumPy leaves)."""

    tokens: Any  # [N, L] int32
    episodes: Episodes  # [N] the positive path's episode
    actions: Any  # [N, T] int32 the positive path as actions (neighbour slots, then STOP)
    neg_episodes: Episodes  # [N * 3] row 3 n + kind: start / goal of the negative
    neg_actions: Any  # [N * 3, T] int32


@dataclasses.dataclass
class PretrainData:
    nav: data_lib.NavData  # the pretraining houses as NavData (splits "train" and "heldout", paths x instructions)
    vln: data_lib.NavData  # the benchmark the run fine-tunes on (its vocabulary)
    train: Pairs
    heldout: Pairs
    unknown_words: int  # tokens of the pretraining instructions that the benchmark's vocabulary lacks


def walk_actions(nbr: np.ndarray, nbr_mask: np.ndarray, nodes: Sequence[int], steps: int) -> np.ndarray:
    """[steps] int32: the neighbour slot of each next viewpoint of the walk ``nodes`` (consecutive ones adjacent),
    then STOP (= K); a walk longer than ``steps - 1`` moves is cut there. ``nbr`` / ``nbr_mask`` [V, K] of its house."""
    k = nbr.shape[-1]
    out = np.full(steps, k, np.int32)
    for t, (a, b) in enumerate(zip(nodes[:-1], nodes[1:])):
        if t >= steps - 1:
            break
        slot = np.nonzero((nbr[a] == b) & nbr_mask[a])[0]
        if not len(slot):
            raise ValueError(f"walk_actions: viewpoints {a} and {b} are not adjacent")
        out[t] = slot[0]
    return out


def negative_walks(houses, ep: Episodes, rng: np.random.Generator) -> list[list[list[int]]]:
    """Per episode the three negative walks of ``NEG_KINDS`` (host side)."""
    nh = np.asarray(houses.next_hop)
    house, plen, path = np.asarray(ep.house), np.asarray(ep.path_len), np.asarray(ep.path)
    by_house: dict = {}
    for i, h in enumerate(house):
        by_house.setdefault(int(h), []).append(i)
    out = []
    for i in range(len(house)):
        h, nodes = int(house[i]), [int(x) for x in path[i, : plen[i]]]
        order = list(nodes)
        while order == nodes:  # a real shuffle (paths have >= 2 viewpoints)
            order = [nodes[j] for j in rng.permutation(len(nodes))]
        shuffled = [order[0]]
        for b in order[1:]:
            shuffled += graph.shortest_path(nh[h], shuffled[-1], b)[1:]
        cut = int(rng.integers(2, len(nodes))) if len(nodes) > 2 else 1
        others = [j for j in by_house[h] if not np.array_equal(path[j, : plen[j]], path[i, : plen[i]])]
        j = int(rng.choice(others)) if others else i
        out.append([shuffled, nodes[:cut], [int(x) for x in path[j, : plen[j]]]])
    return out


def _pairs(houses, ep: Episodes, tokens: np.ndarray, per_path: int, steps: int, rng) -> Pairs:
    """Instruction rows (path i's instructions at rows i * per_path ...) with their positive and negative walks."""
    nbr, nbr_mask = np.asarray(houses.nbr), np.asarray(houses.nbr_mask)
    house, plen, path = np.asarray(ep.house), np.asarray(ep.path_len), np.asarray(ep.path)
    pos = np.stack([walk_actions(nbr[h], nbr_mask[h], path[i, : plen[i]].tolist(), steps) for i, h in enumerate(house)])
    negs = [[w[:steps] for w in ws] for ws in negative_walks(houses, ep, rng)]  # at most steps - 1 moves + STOP
    neg_act = np.stack([walk_actions(nbr[house[i]], nbr_mask[house[i]], w, steps) for i, ws in enumerate(negs)
                        for w in ws])
    rows = np.repeat(np.arange(len(house)), per_path)
    rep = lambda e, r: jax.tree_util.tree_map(lambda x: np.asarray(x)[r], e)  # noqa: E731
    neg_ep = rep(ep, np.repeat(np.arange(len(house)), len(NEG_KINDS)))
    neg_ep = neg_ep.replace(start=np.array([w[0] for ws in negs for w in ws], np.int32),
                            goal=np.array([w[-1] for ws in negs for w in ws], np.int32))
    nrow = (rows[:, None] * len(NEG_KINDS) + np.arange(len(NEG_KINDS))).reshape(-1)
    return Pairs(tokens=np.asarray(tokens, np.int32), episodes=rep(ep, rows), actions=pos[rows],
                 neg_episodes=rep(neg_ep, nrow), neg_actions=neg_act[nrow])


def build_data(run: VLNPretrainConfig, vln: data_lib.NavData | None = None, progress: bool = False) -> PretrainData:
    """The pretraining pairs of ``run`` (deterministic for its seeds). ``vln``: the benchmark's NavData (its
    vocabulary; built from the run's TrainConfig when not given)."""
    tcfg = run.train_config()
    if tcfg.real_r2r or tcfg.features != "auto":
        raise configs_lib.ConfigError(f"pretrain_vln generates houses like the synthetic benchmark {tcfg.dataset!r}: "
                                      f"it needs a synthetic dataset with its own features (features=auto), got "
                                      f"r2r_connectivity={tcfg.r2r_connectivity!r}, features={tcfg.features!r}")
    vln = vln or setup_lib.build_data(tcfg, progress=progress)
    dcfg = dataset_lib.with_speaker(dataset_lib.get_config(tcfg.dataset), tcfg.speaker, tcfg.speaker_noise)
    if tcfg.appearance:  # the run's appearance override (train.build_data applies it to the VLN houses too)
        dcfg = dataclasses.replace(dcfg, appearance=tcfg.appearance)
    ph = pre_lib.build(pre_lib.PretrainConfig(seed=run.house_seed, train_houses=run.train_houses,
                                              heldout_houses=run.heldout_houses, house=dcfg.house,
                                              appearance=dcfg.appearance), progress=progress)
    houses = to_numpy(ph.houses)
    rng = np.random.default_rng(np.random.SeedSequence((run.house_seed, 0x7E57)))
    splits = {}
    for part, n in (("train", run.paths_per_house), ("heldout", run.heldout_paths_per_house)):
        ids = ph.ids(part)
        splits[part] = dataset_lib.sample_episodes(houses, ids, n * len(ids), rng, dcfg,
                                                   first_path_id=len(splits) * 10**6)
    texts = {s: speaker_lib.generate_instructions(houses, ep, dcfg.speaker) for s, ep in splits.items()}
    tokens, unknown = {}, 0
    for s, tx in texts.items():
        k = len(tx[0])
        tok, _, stats = vln.vocab.encode([t for row in tx for t in row], name=f"pretraining {s}", report=False,
                                         return_stats=True)
        unknown += stats.unknown
        tokens[s] = tok.reshape(len(tx), k, -1)
    feats = dataset_lib._features(houses, dcfg, progress)  # the benchmark's own feature pipeline
    ds = dataset_lib.Dataset(config=dataclasses.replace(dcfg, name=f"pretrain-{dcfg.name}"), houses=houses,
                             house_split=ph.part, splits=splits, instructions=texts, tokens=tokens, vocab=vln.vocab,
                             features=feats)
    nav = data_lib.from_synthetic(ds)
    k = tokens["train"].shape[1]
    pairs = {s: _pairs(houses, splits[s], nav.split(s).tokens, k, tcfg.max_steps, rng) for s in splits}
    return PretrainData(nav=nav, vln=vln, train=pairs["train"], heldout=pairs["heldout"], unknown_words=unknown)


def mask_tokens(key, tokens, prob: float, vocab_size: int):
    """BERT masking of the real words of ``tokens`` [B, L] (not <pad> / <eos>): (input tokens, selected [B, L])."""
    k_sel, k_how, k_rand = jax.random.split(key, 3)
    real = tokens >= FIRST_WORD
    sel = real & jax.random.bernoulli(k_sel, prob, tokens.shape)
    how = jax.random.uniform(k_how, tokens.shape)
    rand = jax.random.randint(k_rand, tokens.shape, FIRST_WORD, max(vocab_size, FIRST_WORD + 1))
    inp = jnp.where(sel & (how < 0.8), MASK_ID, jnp.where(sel & (how < 0.9), rand, tokens))
    return inp.astype(jnp.int32), sel


# ----------------------------------------------------------------------------- model and steps


def _last(states, live):
    """[T, B, D] time-major states -> [B, D] the state after each episode's last live step."""
    n = jnp.maximum(live.sum(0), 1) - 1
    return jnp.take_along_axis(states, n[None, :, None], 0)[0]


@dataclasses.dataclass(frozen=True)
class Program:
    """The jitted pieces of a run: ``init(keys [S])``, ``chunk(state [S], world, pairs)`` (``log_every`` steps),
    ``evaluate(params [S], world, batch of held-out pairs, key)`` and the model pieces they share."""

    run: VLNPretrainConfig
    tcfg: configs_lib.TrainConfig
    fns: Any
    agent_cfg: Any
    heads: vlp.PretrainHeads
    init: Any
    chunk: Any
    evaluate: Any


def make_program(run: VLNPretrainConfig, nav: data_lib.NavData) -> Program:
    """The run's Program for data with ``nav``'s vocabulary (memoised: a resumed run in the same process, or the
    same run again, compiles nothing new)."""
    tcfg = run.train_config()
    fns, agent_cfg = setup_lib.make_agent(tcfg, nav)
    key = {k: v for k, v in run.to_dict().items() if k not in ("name", "checkpoint_every", "eval_every")}
    return eval_lib.memo(("pretrain_vln", repr(sorted(key.items())), repr(agent_cfg)),
                         lambda: _program(run, tcfg, fns, agent_cfg))


def _program(run, tcfg, fns, agent_cfg) -> Program:
    env = setup_lib.make_env(tcfg, agent_cfg)
    heads = vlp.PretrainHeads(agent_cfg.vocab_size, agent_cfg.hidden, getattr(agent_cfg, "heads", 2))
    tx = PC.make_optimizer(run)
    steps = tcfg.max_steps

    def replay(params, world, ep, actions, tok, key, train):
        policy = ReplayPolicy(FlaxPolicy(fns, train=train, expose=True))
        return rollout_lib.rollout(env, world, policy, (params, actions), ep, api.Instruction(tok), key)

    def init(key, world, pairs: Pairs):
        k_agent, k_heads, k_run = jax.random.split(key, 3)
        ep, tok = take(pairs.episodes, jnp.arange(2)), pairs.tokens[:2]
        obs, _ = env.reset(world, ep)
        agent = fns.init(k_agent, tok, obs)
        ctx, _ = fns.encode(agent, tok)
        states = jnp.zeros((2, steps, agent_cfg.hidden), jnp.float32)
        head_p = heads.init(k_heads, ctx.words, states, jnp.ones((2, steps), bool))["params"]
        params = {"agent": agent, "heads": head_p}
        return PC.TrainState(params, tx.init(params), k_run, jnp.zeros((), jnp.int32))

    def task_losses(params, world, pairs: Pairs, idx, kind, key):
        k_mask, k_pos, k_neg, k_enc = jax.random.split(key, 4)
        tok = pairs.tokens[idx]
        inp, sel = mask_tokens(k_mask, tok, run.mask_prob, agent_cfg.vocab_size)
        ap, hp = params["agent"], params["heads"]
        pos = replay(ap, world, take(pairs.episodes, idx), pairs.actions[idx], inp, k_pos, True)
        nrow = idx * len(NEG_KINDS) + kind
        neg = replay(ap, world, take(pairs.neg_episodes, nrow), pairs.neg_actions[nrow], inp, k_neg, True)
        ctx, _ = fns.encode(ap, inp, rng=k_enc)
        states = jnp.swapaxes(pos.extras["state"], 0, 1)
        mlm_logits = heads.apply({"params": hp}, ctx.words, states, pos.live.T, method="mlm")
        itm_pos = heads.apply({"params": hp}, _last(pos.extras["state"], pos.live), method="itm")
        itm_neg = heads.apply({"params": hp}, _last(neg.extras["state"], neg.live), method="itm")
        labels = pairs.actions[idx].T
        logits = pos.extras["logits"]
        return {
            "mlm": losses.masked_mean(losses.cross_entropy(mlm_logits, tok), sel),
            "itm": losses.matching_loss(itm_pos, itm_neg),
            "sap": losses.action_loss(logits, labels, pos.live),
        }

    def total(terms):
        return run.weight_mlm * terms["mlm"] + run.weight_itm * terms["itm"] + run.weight_sap * terms["sap"]

    def step(state, world, pairs):
        key, k_idx, k_kind, k_loss = jax.random.split(state.key, 4)
        n = pairs.tokens.shape[0]
        idx = jax.random.randint(k_idx, (run.batch,), 0, n)
        kind = jax.random.randint(k_kind, (run.batch,), 0, len(NEG_KINDS))

        def loss_fn(p):
            terms = task_losses(p, world, pairs, idx, kind, k_loss)
            return total(terms), terms

        (loss, terms), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params)
        updates, opt_state = tx.update(grads, state.opt_state, state.params)
        params = jax.tree_util.tree_map(lambda p, u: p + u, state.params, updates)
        return PC.TrainState(params, opt_state, key, state.step + 1), dict(terms, loss=loss)

    def chunk_one(state, world, pairs):
        return jax.lax.scan(lambda s, _: step(s, world, pairs), state, None, length=run.log_every)

    def eval_one(params, world, pairs, idx, key):
        """Per row of ``idx``: ITM probabilities (positive, each negative kind) and SAP hits / steps / uniform-choice
        chance on the plain instruction; MLM hits / selected / targets on the masked one."""
        ap, hp = params["agent"], params["heads"]
        k_mask, k_m = jax.random.split(key)
        itm = lambda r: jax.nn.sigmoid(heads.apply({"params": hp}, _last(r.extras["state"], r.live),  # noqa: E731
                                                   method="itm"))
        tok = pairs.tokens[idx]
        pos = replay(ap, world, take(pairs.episodes, idx), pairs.actions[idx], tok, key, False)
        out = {"itm_pos": itm(pos)}
        for kind in range(len(NEG_KINDS)):
            nrow = idx * len(NEG_KINDS) + kind
            out[f"itm_neg{kind}"] = itm(replay(ap, world, take(pairs.neg_episodes, nrow), pairs.neg_actions[nrow], tok,
                                               key, False))
        logits, live = pos.extras["logits"], pos.live
        valid = (logits > -1e8).sum(-1)
        out["sap_hit"] = ((jnp.argmax(logits, -1) == pairs.actions[idx].T) & live).sum(0)
        out["sap_steps"] = live.sum(0)
        out["sap_chance"] = jnp.where(live, 1.0 / jnp.maximum(valid, 1), 0.0).sum(0)
        inp, sel = mask_tokens(k_mask, tok, run.mask_prob, agent_cfg.vocab_size)
        posm = replay(ap, world, take(pairs.episodes, idx), pairs.actions[idx], inp, k_m, False)
        ctx, _ = fns.encode(ap, inp)
        mlm = heads.apply({"params": hp}, ctx.words, jnp.swapaxes(posm.extras["state"], 0, 1), posm.live.T,
                          method="mlm")
        hit = (jnp.argmax(mlm, -1) == tok) & sel
        out["mlm_hit"], out["mlm_sel"], out["mlm_target"] = hit.sum(1), sel.sum(1), jnp.where(sel, tok, -1)
        return out

    return Program(run, tcfg, fns, agent_cfg, heads,
                   init=jax.jit(jax.vmap(init, in_axes=(0, None, None))),
                   chunk=jax.jit(jax.vmap(chunk_one, in_axes=(0, None, None))),
                   evaluate=jax.jit(jax.vmap(eval_one, in_axes=(0, None, None, None, None))))


def seed_keys(run: VLNPretrainConfig):
    return jnp.stack([jax.random.PRNGKey(run.seed + s) for s in range(run.seeds)])


# ----------------------------------------------------------------------------- evaluation


def evaluate(prog: Program, params, world, pairs: Pairs, batch: int = 64, seed: int = 0) -> list[dict]:
    """Per seed: held-out ITM accuracy per negative kind and overall (balanced: each positive and each negative
    counts once per kind; chance 0.5), MLM top-1 accuracy at the masked positions with its chance (always the most
    frequent masked word), SAP accuracy with its chance (a uniform choice among the valid actions)."""
    n = int(pairs.tokens.shape[0])
    b = min(batch, n)
    acc: dict = {}
    for st in range(0, n, b):
        idx = np.arange(st, st + b).clip(max=n - 1)  # the last batch padded (one compile)
        out = jax.device_get(prog.evaluate(params, world, pairs, jnp.asarray(idx),
                                           jax.random.PRNGKey(seed * 7919 + st)))
        keep = slice(0, min(b, n - st))
        for k, v in out.items():
            acc.setdefault(k, []).append(np.asarray(v)[:, keep])
    a = {k: np.concatenate(v, 1) for k, v in acc.items()}
    res = []
    for s in range(a["itm_pos"].shape[0]):
        pos = a["itm_pos"][s] > 0.5
        r = {"instructions": n, "itm": {}}
        for kind, name in enumerate(NEG_KINDS):
            r["itm"][name] = float(0.5 * (pos.mean() + (a[f"itm_neg{kind}"][s] < 0.5).mean()))
        r["itm"]["all"] = float(np.mean([r["itm"][k] for k in NEG_KINDS]))
        r["itm"]["positive_recall"] = float(pos.mean())
        targets = a["mlm_target"][s][a["mlm_target"][s] >= 0]
        r["mlm"] = float(a["mlm_hit"][s].sum() / max(a["mlm_sel"][s].sum(), 1))
        r["mlm_chance"] = float(np.bincount(targets).max() / max(len(targets), 1)) if len(targets) else 0.0
        r["sap"] = float(a["sap_hit"][s].sum() / max(a["sap_steps"][s].sum(), 1))
        r["sap_chance"] = float(a["sap_chance"][s].sum() / max(a["sap_steps"][s].sum(), 1))
        res.append(r)
    return res


def _eval_means(per_seed: list[dict]) -> tuple[dict, dict]:
    flat = [{"itm": r["itm"]["all"], **{f"itm_{k.replace(' ', '_')}": r["itm"][k] for k in NEG_KINDS},
             "mlm": r["mlm"], "sap": r["sap"]} for r in per_seed]
    mean = {k: float(np.mean([f[k] for f in flat])) for k in flat[0]}
    return mean, {k: [f[k] for f in flat] for k in flat[0]}


# ----------------------------------------------------------------------------- the run


def _device_pairs(p: Pairs) -> Pairs:
    return jax.tree_util.tree_map(jnp.asarray, p)


def train(run: VLNPretrainConfig, workdir, data: PretrainData | None = None, progress: bool = True,
          stop_after: int | None = None, deadline: float | None = None, log=print) -> dict:
    """Pretrain ``run.seeds`` agents in ``workdir`` (resuming from its newest good checkpoint). ``stop_after``:
    stop once that many steps are done (tests); ``deadline``: a ``time.time()`` after which it checkpoints and
    stops (a rerun resumes). Returns {"state", "program", "data", "history", "before", "after", "steps",
    "resumed_from", "interrupted"}."""
    workdir = Path(fileio.make_dirs(workdir, "pretraining run folder"))
    ck = ckpt_lib.Checkpoints(workdir)
    start = ck.latest_step("latest")
    if start is not None and (workdir / RUN_FILE).exists():
        saved = VLNPretrainConfig.from_dict(fileio.read_json(workdir / RUN_FILE, "pretraining run config")["run"])
        diff = [k for k, v in saved.to_dict().items() if k not in RESUME_FREE and v != run.to_dict()[k]]
        if diff:
            raise configs_lib.ConfigError(f"{workdir}: its checkpoints were written by another pretraining config "
                                          f"(differs in {', '.join(diff)}); use another --workdir")
    data = data or build_data(run, progress=progress)
    prog = make_program(run, data.nav)
    world = data.nav.world(candidate_table=True)
    train_p, held_p = _device_pairs(data.train), _device_pairs(data.heldout)
    state = prog.init(seed_keys(run), world, train_p)
    before = None
    if start is not None:
        state, meta = ck.restore_latest_good("latest", state)
        start = int(meta["iteration"])
        before = meta.get("before")
        log(f"pretrain_vln: resuming {workdir} from step {start}")
    if before is None:
        before = evaluate(prog, state.params, world, held_p)
    start = start or 0
    fileio.write_json(workdir / RUN_FILE, {"run": run.to_dict(), "train_config": prog.tcfg.to_dict(),
                                           "agent": dataclasses.asdict(prog.agent_cfg)}, "pretraining run config",
                      indent=1, default=str)
    data.nav.vocab.save(workdir / "vocab.json")
    logger = logger_lib.MetricsLogger(workdir, resume_from=start if start else None, tensorboard=False)
    n_chunks = math.ceil(run.steps / run.log_every)
    done, history, after = start, [], None
    bar = tqdm(total=n_chunks * run.log_every, initial=start, desc=f"pretrain {run.name} ({run.seeds} seeds)",
               unit="step", disable=not progress, dynamic_ncols=True)
    try:
        while done < n_chunks * run.log_every:
            state, m = prog.chunk(state, world, train_p)
            m = {k: np.asarray(v) for k, v in jax.device_get(m).items()}
            if not all(np.isfinite(v).all() for v in m.values()):
                raise setup_lib.NonFiniteError(f"pretrain_vln: non-finite loss in steps {done}..{done + run.log_every}; "
                                       f"the last good checkpoint is {ck.path('latest')}")
            done += run.log_every
            bar.update(run.log_every)
            mean = {k: float(v.mean()) for k, v in m.items()}
            logger.write(done, "train", mean, {k: v.mean(1).tolist() for k, v in m.items()} if run.seeds > 1 else None)
            history.append({"step": done, **mean})
            bar.set_postfix(loss=f"{mean['loss']:.3f}", itm=f"{mean['itm']:.3f}")
            last = done >= n_chunks * run.log_every
            out_of_time = deadline is not None and not last and time.time() >= deadline
            if last or done % run.eval_every < run.log_every:
                after = evaluate(prog, state.params, world, held_p)
                em, eps = _eval_means(after)
                logger.write(done, "eval/heldout", em, eps if run.seeds > 1 else None)
            if last or out_of_time or done % run.checkpoint_every < run.log_every:
                ck.save("latest", state, {"iteration": done, "before": before})
            if (stop_after is not None and done >= stop_after and not last) or out_of_time:
                break
    finally:
        bar.close()
        logger.close()
        ck.close()
    if after is None and done >= n_chunks * run.log_every:  # a finished run rerun: evaluate its weights
        after = evaluate(prog, state.params, world, held_p)
    return {"state": state, "program": prog, "data": data, "history": history, "before": before, "after": after,
            "steps": done, "resumed_from": start or None, "world": world,
            "interrupted": done < n_chunks * run.log_every}


# ----------------------------------------------------------------------------- fine-tuning from it


def restore(workdir, nav: data_lib.NavData | None = None):
    """(run config, Program, TrainState [S], checkpoint meta) of a pretraining workdir's newest good checkpoint.
    ``nav``: a NavData with the run's vocabulary and view-feature size (the fine-tuning data; default: the
    pretraining pairs, rebuilt)."""
    workdir = Path(workdir)
    meta = fileio.read_json(workdir / RUN_FILE, "pretraining run config", error=ckpt_lib.CheckpointError)
    run = VLNPretrainConfig.from_dict(meta["run"], str(workdir / RUN_FILE))
    if nav is None:
        nav = build_data(run).nav
    prog = make_program(run, nav)
    pairs = _device_pairs(build_pairs_stub(nav, prog.tcfg))
    template = jax.eval_shape(prog.init, seed_keys(run), nav.world(), pairs)
    ck = ckpt_lib.Checkpoints(workdir)
    try:
        state, cmeta = ck.restore_latest_good("latest", template)
    finally:
        ck.close()
    return run, prog, state, cmeta


def build_pairs_stub(nav: data_lib.NavData, tcfg) -> Pairs:
    """Two rows of Pairs with the right shapes (for restore templates), from any split of ``nav``."""
    s = next(iter(nav.splits.values()))
    ep = jax.tree_util.tree_map(lambda x: np.asarray(x)[:2], s.episodes)
    act = np.zeros((2, tcfg.max_steps), np.int32)
    return Pairs(tokens=s.tokens[:2], episodes=ep, actions=act, neg_episodes=ep, neg_actions=act)


def _comparable(cfg) -> dict:
    d = dataclasses.asdict(cfg)
    d.pop("dropout", None)
    return d


def initial_params(cfg: configs_lib.TrainConfig, data: data_lib.NavData, agent_cfg, template):
    """The fine-tuning run's initial agent parameters [S, ...] from ``cfg.init_from`` (seed i <- pretrained seed
    i mod S_pre), shaped and placed like ``template`` (its freshly initialised params). Raises ConfigError when the
    pretraining run's vocabulary or model differ from this run's."""
    workdir = Path(cfg.init_from)
    if not (workdir / RUN_FILE).exists():
        raise configs_lib.ConfigError(f"TrainConfig.init_from={cfg.init_from!r}: not a pretraining workdir (no "
                                      f"{RUN_FILE}; run python -m experiments.pretrain_vln --workdir {cfg.init_from})")
    vocab = ckpt_lib.load_vocab(workdir)
    if vocab != data.vocab:
        raise configs_lib.ConfigError(f"TrainConfig.init_from={cfg.init_from!r}: its vocabulary ({len(vocab)} words) "
                                      f"is not this run's ({len(data.vocab)} words): pretrain with dataset="
                                      f"{cfg.dataset}")
    meta = fileio.read_json(workdir / RUN_FILE, "pretraining run config", error=ckpt_lib.CheckpointError)
    mine, theirs = _comparable(agent_cfg), dict(meta["agent"])
    theirs.pop("dropout", None)
    diff = sorted(k for k in mine if json_safe(mine[k]) != json_safe(theirs.get(k)))
    if diff or cfg.model != meta["train_config"]["model"]:
        raise configs_lib.ConfigError(
            f"TrainConfig.init_from={cfg.init_from!r}: the pretrained model ({meta['train_config']['model']}) differs "
            f"from this run's ({cfg.model}) in {', '.join(f'{k}: {theirs.get(k)!r} vs {mine[k]!r}' for k in diff)}")
    _, _, state, _ = restore(workdir, nav=data)
    agent = state.params["agent"]
    s_pre = jax.tree_util.tree_leaves(agent)[0].shape[0]
    pick = jnp.asarray([i % s_pre for i in range(cfg.num_seeds)])
    new = jax.tree_util.tree_map(lambda p: p[pick], agent)
    if jax.tree_util.tree_structure(new) != jax.tree_util.tree_structure(template):
        raise configs_lib.ConfigError(f"TrainConfig.init_from={cfg.init_from!r}: the pretrained parameters do not "
                                      f"have this model's structure")
    return jax.tree_util.tree_map(lambda p, t: jax.device_put(p.astype(t.dtype), t.sharding), new, template)


def json_safe(v):
    return list(v) if isinstance(v, tuple) else v
