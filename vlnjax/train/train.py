"""Training: one jitted function per iteration (rollout scan + loss + grad + Adam), vmapped over seeds.

    data = data_lib.from_synthetic("tiny")
    cfg = configs.get_config("follower_tiny")
    fns, agent_cfg = make_agent(cfg, data)
    world, train = make_world(cfg, data, agent_cfg), data.arrays("train", cfg.blank_language)
    state = init_train_state(cfg, data, fns, world, train)           # TrainState with a leading seed axis [S]
    train_step = make_train_step(cfg, data, fns)                      # jit(vmap(update over seeds))
    state, metrics = train_step(state, world, train)                  # metrics: {name: [S]} on device
    policy, env = policy_and_env(cfg, fns, agent_cfg)                 # for vlnjax.train.evaluate.evaluate

Purity: the batch of iteration i is a function of (seed, i) only (an epoch-wise permutation of the train rows
drawn from ``fold_in(key, 1)``), and so is every other random draw (``fold_in(fold_in(key, 2), i)``), so a run
restored from a checkpoint continues exactly as an uninterrupted one.

Non-finite values: every iteration checks each loss term, the gradient norm and the updated parameters. If one
is NaN/Inf the update is *not* applied (the state stays the last good one, ``step`` does not advance) and the
state records ``bad_step`` (the iteration) and ``bad_term`` (index into ``TERMS``); the host loop notices at its
next log/checkpoint/eval point and stops with ``NonFiniteError`` naming both, keeping the last good checkpoint.

Devices: the step is data-parallel over a ("seed", "data") mesh of ``cfg.num_devices`` devices (all by default;
see ``vlnjax.train.parallel``): the episode batch is sharded along "data", the state replicated (or sharded over
"seed"), and the compiler averages the gradients. The batch does not depend on the device count.

``train_and_evaluate(cfg, workdir)`` is the whole run: tqdm progress bar, metrics every ``log_every`` iterations
to ``workdir/metrics.jsonl`` and TensorBoard, evaluation every ``eval_every`` (greedy decoding on
``cfg.eval_splits``, R2R metrics, results JSON), Orbax checkpoints (latest every ``checkpoint_every``; best by
SPL on ``cfg.select_split``, val_seen by default, mean over seeds, recorded in ``best.json``), resume from the latest
checkpoint of ``workdir``. A fresh run (no checkpoint to resume) first clears what an earlier run left in the workdir
(``RUN_OUTPUTS``: TensorBoard events, results files, best / final metrics), so old and new never mix; a resumed run
keeps them (TensorBoard and metrics.jsonl purge the steps after the checkpoint). The progress bar shows the loss and
``train_SR`` (success of the training rollouts under the config's forcing, not a validation score); its rate and
ETA start after the first step, which compiles.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from pathlib import Path
from typing import Any

import chex
import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from vlnjax.agents.policy import FlaxPolicy, ReplayPolicy
from vlnjax.env import api
from vlnjax.env import rollout as rollout_lib
from vlnjax.env.world.types import take
from vlnjax.train import checkpoint as ckpt_lib
from vlnjax.train import configs as configs_lib
from vlnjax.train import dagger as dagger_lib
from vlnjax.train import data as data_lib
from vlnjax.train import evaluate as eval_lib
from vlnjax.train import logger as logger_lib
from vlnjax.train import augment, losses, neural_speaker, parallel
from vlnjax.train import pretrain_vln
from vlnjax.train.setup import NonFiniteError, build_data, check_config, make_agent, make_env  # noqa: F401 (train.X)

TERMS = ("action", "progress", "room", "rl_policy", "rl_value", "rl_entropy", "loss", "grad_norm", "update", "speaker",
         "retell", "aux_progress", "angle", "match")
SELECT_METRIC = "SPL"  # the best checkpoint: the highest mean-over-seeds SPL on cfg.select_split (BLEU-4 for the speaker)
RUN_OUTPUTS = ("tb", "results", "final_metrics.json", "best.json")  # what a fresh run clears (besides checkpoints)


@struct.dataclass
class TrainState:
    params: Any
    opt_state: Any
    step: jax.Array  # int32: iterations applied
    key: jax.Array  # PRNGKey (uint32[2]) of the seed; every draw is fold_in(key, ...) of the iteration
    bad_step: jax.Array  # int32: first iteration with a non-finite loss/update, -1 if none
    bad_term: jax.Array  # int32 index into TERMS, -1 if none
    rl_baseline: jax.Array  # [max_steps] float32: REINFORCE's moving-average baseline of the returns G_t
    aux: Any = None  # the AuxRN heads' parameters (None: no AuxRN term on); trained with params
    dagger: Any = None  # DAgger's on-device buffer (dagger.Buffer; None unless forcing="dagger")


# ----------------------------------------------------------------------------- pieces


def _restart_clock(bar, n: int) -> None:
    """Show ``n`` iterations done and start the bar's clock now, so its rate and ETA leave out what came before
    (the first step's compilation)."""
    bar.reset()
    bar.n = bar.last_print_n = bar.initial = n
    bar.refresh()


def make_world(cfg: configs_lib.TrainConfig, data: data_lib.NavData, agent_cfg) -> api.World:
    """The device tables a config runs on: ``data.world`` with the candidate-major table when the model reads
    candidates (``cfg.candidate_table``) and the rendered view table in pixels mode."""
    env = make_env(cfg, agent_cfg)
    if cfg.env == "robot":  # observations are rendered at the true pose; the robot adds its occupancy grids
        from vlnjax.env.robot import env as robot_env

        return robot_env.robot_world(data.world(cfg.blank_vision), model_cfg=env.model, names=list(data.scans.scans))
    cand = cfg.candidate_table and "cand_feat" in env.observe
    return data.world(cfg.blank_vision, candidate_table=cand, pixels=env.render if env.obs_mode == "pixels" else None)


def policy_and_env(cfg: configs_lib.TrainConfig, fns, agent_cfg=None):
    """(the evaluation policy of a trained model, its environment): what ``evaluate.evaluate`` takes."""
    agent_cfg = agent_cfg or fns.model.cfg
    return FlaxPolicy(fns), make_env(cfg, agent_cfg)


def learning_rate(cfg: configs_lib.TrainConfig):
    """The config's learning rate: the constant ``lr``, or a schedule of the iteration (``warmup`` linear steps from
    0, then constant or a cosine decay to ``lr / 10`` at ``iterations``)."""
    if cfg.warmup == 0 and cfg.lr_schedule == "constant":
        return cfg.lr
    rest = max(cfg.iterations - cfg.warmup, 1)
    after = (optax.constant_schedule(cfg.lr) if cfg.lr_schedule == "constant"
             else optax.cosine_decay_schedule(cfg.lr, rest, alpha=0.1))
    if cfg.warmup == 0:
        return after
    return optax.join_schedules([optax.linear_schedule(0.0, cfg.lr, cfg.warmup), after], [cfg.warmup])


def make_optimizer(cfg: configs_lib.TrainConfig) -> optax.GradientTransformation:
    adam = optax.adam(learning_rate(cfg))
    return optax.chain(optax.clip_by_global_norm(cfg.grad_clip), adam) if cfg.grad_clip > 0 else adam


batch_indices = data_lib.batch_indices  # the row stream (in data: augment draws from it too)


def _all_finite(tree):
    leaves = jax.tree_util.tree_leaves(tree)
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves])) if leaves else jnp.array(True)


def _check_sizes(cfg, data):
    if cfg.train_split not in data.splits:
        raise configs_lib.ConfigError(
            f"train_split={cfg.train_split!r} is not a split of {data.name} ({sorted(data.splits)})")
    m = data.split(cfg.train_split).size
    if cfg.batch_size > m:
        raise configs_lib.ConfigError(
            f"batch_size={cfg.batch_size} exceeds the {m} training instructions of {data.name}/{cfg.train_split}")
    missing = [s for s in cfg.eval_splits if s not in data.splits]
    if missing:
        raise configs_lib.ConfigError(f"eval_splits {missing} are not splits of {data.name} ({sorted(data.splits)})")
    if not data.split(cfg.train_split).goal_known.all():
        raise configs_lib.ConfigError(f"split {cfg.train_split!r} has episodes without a goal; it cannot train")


# ----------------------------------------------------------------------------- init / update


def _trainable(state_params, aux):
    return state_params if aux is None else (state_params, aux)


def make_init(cfg: configs_lib.TrainConfig, fns, agent_cfg):
    tx = make_optimizer(cfg)
    env = make_env(cfg, agent_cfg)
    heads = losses.aux_heads(cfg, agent_cfg)

    def init(key, world, arrays):
        b = min(2, arrays.size)
        ep = take(arrays.episodes, jnp.arange(b))
        obs, _ = env.reset(world, ep, key)
        tok = arrays.tokens[:b]
        params = fns.init(jax.random.fold_in(key, 0), tok, obs)
        aux = None
        if heads is not None:  # the heads read the decision state and the word states: shapes from one step
            ctx, carry = fns.encode(params, tok)
            _, out = fns.step(params, carry, ctx, obs, fns.start_feature(params, obs))
            if out.state is None:
                raise configs_lib.ConfigError(f"the AuxRN terms {list(heads.cfg.terms)} need the model's decision "
                                              f"state; {cfg.model!r} exposes none (StepOut.state)")
            aux = heads.init(jax.random.fold_in(key, 3), out.state[:, None], jnp.ones((b, 1), bool), tok,
                             losses.pooled_words(fns, params, tok))["params"]
        buf = dagger_lib.empty(cfg.dagger_capacity, cfg.max_steps) if cfg.forcing == "dagger" else None
        return TrainState(params=params, opt_state=tx.init(_trainable(params, aux)), step=jnp.zeros((), jnp.int32),
                          key=key, bad_step=jnp.full((), -1, jnp.int32), bad_term=jnp.full((), -1, jnp.int32),
                          rl_baseline=jnp.zeros((cfg.max_steps,), jnp.float32), aux=aux, dagger=buf)

    return init


def seed_keys(seeds):
    return jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])


def _program_key(kind: str, cfg: configs_lib.TrainConfig, fns, agent_cfg, *extra):
    d = cfg.to_dict()
    for k in configs_lib.RESUME_FREE + ("seeds", "eval_splits", "decode", "select_split"):
        d.pop(k, None)
    return (kind, type(fns.model).__qualname__, repr(fns.model.cfg), repr(agent_cfg),
            json.dumps(d, sort_keys=True, default=str)) + extra


def init_train_state(cfg, data, fns, world, arrays, agent_cfg=None, mesh=None) -> TrainState:
    """TrainState of every seed, stacked on a leading axis [S], placed with the train step's state sharding on
    ``mesh`` (default ``parallel.mesh_for(cfg)``), as a checkpoint restored into it is."""
    agent_cfg = agent_cfg or fns.model.cfg
    mesh = parallel.mesh_for(cfg, mesh)
    one = make_init(cfg, fns, agent_cfg)
    # lax.map, not vmap, over the seeds: vmapped orthogonal initialisers (the LSTMs') become a batched QR, and
    # jaxlib's CPU LAPACK kernels parallelise a batch on the intra-op pool they run on, which deadlocks when that
    # pool has 2 threads (2-core machines; reference sizes, >= 2 seeds). Initialising seed by seed costs nothing.
    init = eval_lib.memo(_program_key("init", cfg, fns, agent_cfg),
                 lambda: jax.jit(lambda keys, t, a: jax.lax.map(lambda k: one(k, t, a), keys)))
    return jax.device_put(init(seed_keys(cfg.seeds), world, arrays), parallel.state_sharding(mesh, cfg.num_seeds))


def make_update(cfg: configs_lib.TrainConfig, fns, agent_cfg, shard_batch=None):
    """The single-seed iteration ``update(state, world, arrays) -> (state, metrics)`` (pure, unjitted).

    The batch is drawn from all rows of ``arrays`` (a SplitArrays, normally the train split); ``shard_batch``
    (e.g. ``parallel.batch_constraint``) is applied to the drawn (episodes, tokens)."""
    env = make_env(cfg, agent_cfg)
    heads = losses.aux_heads(cfg, agent_cfg)
    # augmented rows: their feature masks
    policy = augment.wrap_policy(cfg, FlaxPolicy(fns, train=True, expose=heads is not None))
    tx = make_optimizer(cfg)
    dagger = cfg.forcing == "dagger"  # the IL rollout re-rolls stored trajectories (ReplayPolicy, mode "policy")
    il_cfg = rollout_lib.RolloutConfig(mode="policy" if dagger else cfg.forcing, mixed_ratio=cfg.mixed_ratio,
                                       unroll=cfg.scan_unroll)
    rl_cfg = rollout_lib.RolloutConfig(mode="student", unroll=cfg.scan_unroll)

    def loss_fn(trainable, world, ep, tok, k_il, k_rl, rl_on, baseline, replay=None):
        params, aux_p = trainable if heads is not None else (trainable, None)
        instruction = tok if isinstance(tok, api.Instruction) else api.Instruction(tokens=tok)
        tok = instruction.tokens
        if replay is None:
            ro = rollout_lib.rollout(env, world, policy, params, ep, instruction, k_il, il_cfg)
            labels, live = ro.teacher, ro.live
        else:  # DAgger: the stored trajectories, labelled when they were collected
            ro = rollout_lib.rollout(env, world, ReplayPolicy(policy), (params, replay["actions"]), ep, instruction,
                                     k_il, il_cfg)
            labels, live = replay["teacher"].T, replay["live"].T
        ex, lab = ro.extras, ro.labels
        terms = {"action": losses.action_loss(ex["logits"], labels, live)}
        total = cfg.weight_action * terms["action"]
        if "progress" in ex and cfg.weight_progress > 0:
            terms["progress"] = losses.progress_loss(ex["progress"], lab["progress_target"], live)
            total = total + cfg.weight_progress * terms["progress"]
        if "room_logits" in ex and cfg.weight_room > 0:
            terms["room"] = losses.room_loss(ex["room_logits"], lab["room_target"], live)
            total = total + cfg.weight_room * terms["room"]
        if heads is not None:  # AuxRN: only the terms with weight > 0 have heads
            text = losses.pooled_words(fns, params, tok) if "match" in heads.cfg.terms else None
            for term, value in losses.auxrn_losses(heads, aux_p, ro, tok, ep.path_len, text).items():
                terms[term] = value
                total = total + losses.aux_weight(cfg, term) * value
        aux = {"train_SR": ro.success(world.houses).mean(), "train_steps": ro.final.t.mean().astype(jnp.float32)}
        if cfg.rl:
            rr = ro if cfg.forcing == "student" else rollout_lib.rollout(
                env, world, policy, params, ep, instruction, k_rl, rl_cfg)
            if cfg.rl_algo == "reinforce":
                rl, aux["returns_mean"] = losses.reinforce_loss(rr.extras["logits"], rr.action, rr.reward, rr.live,
                                                                cfg.gamma, baseline)
                rl_total = rl["rl_policy"] - cfg.entropy_coef * rl["rl_entropy"]
            else:
                rl = losses.a2c_loss(rr.extras["logits"], rr.action, rr.extras["value"], rr.reward, rr.live, cfg.gamma)
                rl_total = rl["rl_policy"] + cfg.value_coef * rl["rl_value"] - cfg.entropy_coef * rl["rl_entropy"]
            terms.update(rl)
            total = total + rl_on * cfg.rl_weight * rl_total  # rl_on: 0 during the imitation warm-up (rl_start)
            aux["rl_SR"] = rr.success(world.houses).mean()
            aux["rl_return"] = (rr.reward.sum(0)).mean()
        return total, (terms, aux)

    if neural_speaker.is_speaker(cfg):  # the neural speaker: teacher-forced word cross-entropy on the reference routes
        loss_fn = neural_speaker.make_loss(cfg, fns, env)
    grad_fn = jax.value_and_grad(loss_fn, has_aux=True)

    def update(state: TrainState, world, arrays):
        it = state.step
        num_rows = arrays.tokens.shape[0]
        if cfg.batch_size > num_rows:
            raise configs_lib.ConfigError(f"batch_size={cfg.batch_size} exceeds the {num_rows} rows to train on")
        if isinstance(arrays, augment.AugArrays):  # train + augmented rows, by the config's schedule
            ep, tok = augment.draw_batch(cfg, state.key, it, arrays, world.features.shape[-1])
        else:
            idx = batch_indices(jax.random.fold_in(state.key, 1), it, num_rows, cfg.batch_size)
            ep, tok = take(arrays.episodes, idx), arrays.tokens[idx]
        if shard_batch is not None:
            ep, tok = shard_batch((ep, tok))
        k_il, k_rl = jax.random.split(jax.random.fold_in(jax.random.fold_in(state.key, 2), it))
        rl_on = (it >= cfg.rl_start).astype(jnp.float32)
        buf, replay, collected = state.dagger, None, {}
        if dagger:  # collect with the beta-mixture, aggregate, then train on a draw from the whole aggregate
            k_col, k_buf = jax.random.split(jax.random.fold_in(jax.random.fold_in(state.key, 3), it))
            beta = dagger_lib.beta(cfg, it)
            col_cfg = rollout_lib.RolloutConfig(mode="mixed", mixed_ratio=beta, unroll=cfg.scan_unroll)
            rc = rollout_lib.rollout(env, world, FlaxPolicy(fns), state.params, ep, api.Instruction(tok), k_col,
                                     col_cfg)
            buf = dagger_lib.add(buf, idx, rc.action, rc.teacher, rc.live, dagger_lib.round_of(cfg, it))
            replay = dagger_lib.batch(buf, dagger_lib.sample(buf, k_buf, cfg.batch_size))
            ep, tok = take(arrays.episodes, replay["row"]), arrays.tokens[replay["row"]]
            if shard_batch is not None:
                ep, tok, replay = shard_batch((ep, tok, replay))
            collected = {"train_SR": rc.success(world.houses).mean(), "train_steps": rc.final.t.mean().astype(
                jnp.float32), "dagger_beta": beta, "dagger_fill": buf.fill.astype(jnp.float32)}
        trainable = _trainable(state.params, state.aux)
        extra = () if replay is None else (replay,)  # DAgger's stored trajectories (other losses take none)
        (loss, (terms, aux)), grads = grad_fn(trainable, world, ep, tok, k_il, k_rl, rl_on, state.rl_baseline,
                                              *extra)
        aux.update(collected)
        baseline = state.rl_baseline
        if "returns_mean" in aux:
            d = cfg.baseline_decay
            moved = d * baseline + (1.0 - d) * aux.pop("returns_mean")
            baseline = jnp.where(rl_on > 0, moved, baseline)
        gnorm = optax.tree.norm(grads)
        updates, opt_state = tx.update(grads, state.opt_state, trainable)
        new_trainable = optax.apply_updates(trainable, updates)
        params, aux_p = new_trainable if state.aux is not None else (new_trainable, None)
        checks = {t: jnp.isfinite(terms[t]) for t in TERMS if t in terms}
        checks.update(loss=jnp.isfinite(loss), grad_norm=jnp.isfinite(gnorm), update=_all_finite(new_trainable))
        names = [t for t in TERMS if t in checks]
        flags = jnp.stack([checks[t] for t in names])
        ok = jnp.all(flags) & (state.bad_step < 0)
        first = jnp.asarray([TERMS.index(t) for t in names], jnp.int32)[jnp.argmin(flags)]
        new_bad = (state.bad_step < 0) & ~jnp.all(flags)
        good = state.replace(params=params, aux=aux_p, opt_state=opt_state, step=it + 1, rl_baseline=baseline,
                             dagger=buf)
        new = jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), good, state)
        new = new.replace(bad_step=jnp.where(new_bad, it, state.bad_step),
                          bad_term=jnp.where(new_bad, first, state.bad_term))
        metrics = dict(terms, **aux, loss=loss, grad_norm=gnorm, iteration=it, rl_on=rl_on) if cfg.rl else \
            dict(terms, **aux, loss=loss, grad_norm=gnorm, iteration=it)
        return new, metrics

    return update


def make_train_step(cfg: configs_lib.TrainConfig, data: data_lib.NavData, fns, agent_cfg=None,
                    max_traces: int | None = None, mesh=None):
    """``train_step(state [S], world, arrays) -> (state, metrics {name: [S]})``: one jitted program for all seeds,
    data-parallel over ``mesh`` (default ``parallel.mesh_for(cfg)``, all devices): the batch is sharded along
    "data", state and metrics have ``parallel.state_sharding``, world and arrays are replicated (pass them through
    ``parallel.put_replicated`` once to avoid a copy per call).

    ``max_traces``: fail (chex.assert_max_traces) if the iteration is traced more often, i.e. recompiles.
    """
    _check_sizes(cfg, data)
    agent_cfg = agent_cfg or fns.model.cfg
    mesh = parallel.mesh_for(cfg, mesh)
    parallel.check_batch(mesh, cfg.num_seeds, cfg.batch_size)

    def build():
        update = make_update(cfg, fns, agent_cfg, shard_batch=parallel.batch_constraint(mesh, cfg.num_seeds))
        if max_traces is not None:

            update = chex.assert_max_traces(update, n=max_traces)
        state_sh, repl = parallel.state_sharding(mesh, cfg.num_seeds), parallel.replicated(mesh)
        step = jax.vmap(update, in_axes=(0, None, None), spmd_axis_name=parallel.seed_spec(mesh, cfg.num_seeds))
        return jax.jit(step, in_shardings=(state_sh, repl, repl), out_shardings=(state_sh, state_sh),
                       donate_argnums=(0,))

    return eval_lib.memo(_program_key("train_step", cfg, fns, agent_cfg, max_traces, mesh), build)


def evaluate_run(cfg: configs_lib.TrainConfig, data: data_lib.NavData, params, splits=None, decode: str | None = None,
                 batch_size: int | None = None, fns=None, agent_cfg=None, **options) -> dict:
    """``{split: EvalResult}`` of a config's trained ``params`` (leading seed axis [S]) through the one evaluator
    (``evaluate.evaluate``), with any decoder and its options (default: ``cfg.decode`` on ``cfg.eval_splits``)."""
    if fns is None:
        fns, agent_cfg = make_agent(cfg, data)
    policy, env = policy_and_env(cfg, fns, agent_cfg)
    world = make_world(cfg, data, agent_cfg)
    return {split: eval_lib.evaluate(policy, params, env, data, split, decode or cfg.decode, cfg.seeds,
                                     batch_size or cfg.eval_batch_size, world=world,
                                     blank_language=cfg.blank_language, **options)
            for split in splits or cfg.eval_splits}


# ----------------------------------------------------------------------------- the run


def dataset_config(cfg: configs_lib.TrainConfig):
    """The synthetic DatasetConfig ``build_data(cfg)`` builds (None for real R2R files): what its results were
    measured on (``dataset.record``)."""
    if cfg.real_r2r:
        return None
    extra = {"appearance": cfg.appearance} if cfg.appearance else {}
    return data_lib.dataset_config(cfg.dataset, cfg.features, cfg.speaker, cfg.speaker_noise, **extra)


def _host(tree):
    return jax.tree_util.tree_map(np.asarray, jax.device_get(tree))


def _mean_metrics(pending: list) -> tuple[dict, dict]:
    """Mean over iterations and seeds of a list of {name: [S]} (host), and per-seed means."""
    stacked = {k: np.stack([np.asarray(p[k], np.float64) for p in pending]) for k in pending[0] if k != "iteration"}
    mean = {k: float(v.mean()) for k, v in stacked.items()}
    per_seed = {k: v.mean(0).tolist() for k, v in stacked.items()}
    return mean, per_seed


def _nonfinite_message(cfg, state_host, pending_host, seeds, ckpt_note) -> str:
    bad = np.asarray(state_host.bad_step)
    s = int(np.argmax(bad >= 0))
    it, term = int(bad[s]), TERMS[int(np.asarray(state_host.bad_term)[s])]
    val = ""
    for p in pending_host:
        if int(np.asarray(p["iteration"])[s]) == it and term in p:
            val = f" = {float(np.asarray(p[term])[s])}"
            break
    what = {"update": "the parameter update (params after the Adam step)", "grad_norm": "the gradient norm"}.get(
        term, f"loss term {term!r}")
    return (f"non-finite value at iteration {it} (seed {seeds[s]}): {what}{val}. Training stopped; the update of "
            f"iteration {it} (counting from 0) was not applied. {ckpt_note} (config {cfg.name!r}: check lr={cfg.lr}, "
            f"grad_clip={cfg.grad_clip}, the feature table and the loss weights)")


def train_and_evaluate(cfg: configs_lib.TrainConfig, workdir, *, data: data_lib.NavData | None = None,
                       stop_after: int | None = None, progress: bool = True, resume: bool = True,
                       mesh=None, deadline: float | None = None) -> dict:
    """Train ``cfg`` in ``workdir`` (resuming from its latest checkpoint), evaluating and checkpointing.

    ``data``: a prebuilt NavData (default ``build_data(cfg)``). ``stop_after``: simulate a crash once this many
    iterations are done (no final checkpoint/eval), for testing resume. ``deadline`` (a ``time.time()``): once it
    has passed, checkpoint the latest state and stop (``interrupted``; rerun to resume). ``mesh``: the device mesh
    (default ``parallel.mesh_for(cfg)``: ``cfg.num_devices`` devices). ``resume=False`` deletes the workdir's
    old checkpoints and starts over. Returns {"state", "final_eval",
    "best_spl", "iterations", "interrupted", "workdir"}. Raises ``NonFiniteError`` on NaN/Inf (see module doc).
    """

    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    if not resume and (workdir / "checkpoints").exists():

        print(f"vlnjax: resume=False: removing the old checkpoints in {workdir / 'checkpoints'}")
        shutil.rmtree(workdir / "checkpoints")
    ck = ckpt_lib.Checkpoints(workdir)
    start = ck.latest_step("latest")
    saved_vocab = None
    if start is not None:
        cfg_file = workdir / "config.json"
        if cfg_file.exists():
            configs_lib.check_resume(configs_lib.load_config_json(cfg_file), cfg, f"checkpoint in {workdir}")
        if (workdir / "vocab.json").exists():
            saved_vocab = ckpt_lib.load_vocab(workdir)
    data = data or build_data(cfg, vocab=saved_vocab, progress=progress)
    if saved_vocab is not None and saved_vocab != data.vocab:
        raise configs_lib.ConfigError(f"{workdir / 'vocab.json'}: the checkpoint's vocabulary differs from the data's "
                                      f"({len(saved_vocab)} vs {len(data.vocab)} words)")
    _check_sizes(cfg, data)
    mesh = parallel.mesh_for(cfg, mesh)
    parallel.check_batch(mesh, cfg.num_seeds, cfg.batch_size)
    fns, agent_cfg = make_agent(cfg, data)
    world = parallel.put_replicated(make_world(cfg, data, agent_cfg), mesh)
    rows = parallel.put_replicated(augment.train_arrays(cfg, data), mesh)  # the train split (+ cfg.aug_tasks)
    eval_arrays = {s: data.arrays(s, cfg.blank_language) for s in cfg.eval_splits}
    state = init_train_state(cfg, data, fns, world, rows, agent_cfg, mesh)
    if start is None and cfg.init_from:  # fine-tuning: start from the pretrained agent (a resumed run has its own)
        state = state.replace(params=pretrain_vln.initial_params(cfg, data, agent_cfg, state.params))
    best_spl, history = -math.inf, []
    if start is not None:
        state, meta = ck.restore_latest_good("latest", state)  # verified; falls back past damaged ones, saying so
        best_spl = meta.get("best_spl", -math.inf)
        best_spl = -math.inf if best_spl is None else best_spl
        if meta.get("select_split", "val_unseen") != cfg.select_split:  # runs before select_split chose on val_unseen
            print(f"vlnjax: the best checkpoint so far was selected on {meta.get('select_split', 'val_unseen')}; "
                  f"selecting on {cfg.select_split} from here on")
            best_spl = -math.inf
        start = int(np.asarray(state.step).reshape(-1)[0])
    start = start or 0
    if not start:  # a fresh run: nothing an earlier run wrote here stays to be mixed with this one's
        old = [n for n in RUN_OUTPUTS if (workdir / n).exists()]
        for n in old:
            shutil.rmtree(workdir / n) if (workdir / n).is_dir() else (workdir / n).unlink()
        if old:
            print(f"vlnjax: a fresh run in {workdir}: removed the earlier run's {', '.join(old)}")
    ckpt_lib.save_run_files(workdir, cfg, data.vocab)
    log = logger_lib.MetricsLogger(workdir, resume_from=start if start else None)
    train_step = make_train_step(cfg, data, fns, agent_cfg, mesh=mesh)
    policy, env = policy_and_env(cfg, fns, agent_cfg)
    eval_fn = eval_lib.make_eval_fn(policy, env, cfg.decode)
    speaker = neural_speaker.is_speaker(cfg)  # evaluated by BLEU on the paths of the eval splits
    select_metric = neural_speaker.BEST_METRIC if speaker else SELECT_METRIC

    def last_ckpt_note():
        s = ck.latest_step("latest")
        return f"Last good checkpoint: {ck.path('latest', s)}" if s is not None else "No checkpoint was written yet"

    def evaluate(it, write_files: bool):
        out = {}
        for split in cfg.eval_splits:
            if speaker:
                res = neural_speaker.evaluate_split(fns.model, state.params, env, world, data, split,
                                                    cfg.eval_batch_size, cfg.seeds)
            else:
                res = eval_lib.evaluate_split(eval_fn, state.params, world, data, eval_arrays[split], split,
                                              cfg.eval_batch_size, cfg.seeds)
            out[split] = res
            per_seed = {k: [d[k] for d in res.per_seed] for k in res.per_seed[0]} if cfg.num_seeds > 1 else None
            log.write(it, f"eval/{split}", res.mean, per_seed)
            if write_files:
                for si, seed in enumerate(cfg.seeds):
                    suffix = "" if cfg.num_seeds == 1 else f"_seed{seed}"
                    if speaker:
                        neural_speaker.write_texts(workdir / "results" / f"{split}_speaker{suffix}.json", data,
                                                   res.paths, res.texts[si])
                        continue
                    eval_lib.write_results(workdir / "results" / f"{split}{suffix}.json", data, split,
                                           res.traj[si], res.traj_len[si])
        return out

    pending, final_eval, interrupted, it = [], None, False, start
    t_last, it_last = time.time(), start
    bar = tqdm(total=cfg.iterations, initial=start, desc=cfg.name, unit="it", disable=not progress, dynamic_ncols=True)
    try:
        while it < cfg.iterations:
            state, m = train_step(state, world, rows)
            pending.append(m)
            it += 1
            if it == start + 1:  # the first step of a process compiles: start the rate and ETA after it
                _restart_clock(bar, it)
            else:
                bar.update(1)
            last = it == cfg.iterations
            do_log = last or (cfg.log_every and it % cfg.log_every == 0)
            out_of_time = deadline is not None and not last and time.time() >= deadline
            do_ckpt = last or out_of_time or (cfg.checkpoint_every and it % cfg.checkpoint_every == 0)
            do_eval = bool(cfg.eval_every) and (last or it % cfg.eval_every == 0)
            crash = stop_after is not None and it >= stop_after
            if do_log or do_ckpt or do_eval or crash:
                host_pending = _host(pending)
                st_flags = _host(state.replace(params=None, opt_state=None))
                if (np.asarray(st_flags.bad_step) >= 0).any():
                    msg = _nonfinite_message(cfg, st_flags, host_pending, cfg.seeds, last_ckpt_note())
                    log.write(it, "error", {"nonfinite": 1.0})
                    raise NonFiniteError(msg)
                mean, per_seed = _mean_metrics(host_pending)
                now = time.time()
                mean["ms_per_iteration"] = 1000.0 * (now - t_last) / max(it - it_last, 1)
                t_last, it_last = now, it
                log.write(it, "train", mean, per_seed if cfg.num_seeds > 1 else None)
                history.append({"iteration": it, **mean})
                # train_SR: the training rollouts' success (under the config's forcing), not a validation score
                bar.set_postfix(loss=f"{mean['loss']:.3f}", **({"train_SR": f"{mean['train_SR']:.2f}"}
                                                               if "train_SR" in mean else {}))
                pending = []
            if crash:
                interrupted = True
                break
            if do_eval and not out_of_time:
                final_eval = evaluate(it, write_files=last)
                spl = final_eval[cfg.select_split].mean[select_metric]
                if spl > best_spl:
                    best_spl = spl
                    best = {"iteration": it, "select_split": cfg.select_split, "metric": select_metric,
                            "best_spl": spl, "metrics": eval_lib.metrics_json({k: v.mean for k, v in final_eval.items()})}
                    ck.save("best", state, best)
                    ckpt_lib.write_json(workdir / "best.json", best)
                t_last = time.time()
            if do_ckpt:
                ck.save("latest", state, {"iteration": it, "select_split": cfg.select_split,
                                          "best_spl": None if best_spl == -math.inf else best_spl})
                t_last = time.time()
            if out_of_time:
                interrupted = True
                break
    finally:
        bar.close()
        log.close()
        ck.close()
    if final_eval is not None and not interrupted:
        ckpt_lib.write_json(workdir / "final_metrics.json",
                            eval_lib.metrics_json({k: v.mean for k, v in final_eval.items()}))
    return {"state": state, "final_eval": final_eval, "best_spl": best_spl, "iterations": it,
            "interrupted": interrupted, "workdir": workdir, "history": history, "data": data}


def load_run(path, data: data_lib.NavData | None = None):
    """Restore a checkpoint for evaluation: ``path`` is a workdir (its best checkpoint, else latest),
    ``workdir/checkpoints/<latest|best>`` or ``.../<iteration>``.

    Returns ``(cfg, data, fns, agent_cfg, state, meta)``; the data are rebuilt from the saved config with the
    saved vocabulary (so token ids match the model).
    """
    workdir, kind, step = ckpt_lib.locate(path)
    cfg = configs_lib.load_config_json(workdir / "config.json")
    vocab = ckpt_lib.load_vocab(workdir)
    data = data or build_data(cfg, vocab=vocab)
    if data.vocab != vocab:
        raise configs_lib.ConfigError(f"{workdir / 'vocab.json'}: the checkpoint's vocabulary differs from the "
                                      f"data's ({len(vocab)} vs {len(data.vocab)} words)")
    fns, agent_cfg = make_agent(cfg, data)
    world = data.world(cfg.blank_vision)
    arrays = data.arrays(cfg.train_split if cfg.train_split in data.splits else next(iter(data.splits)),
                         cfg.blank_language)
    template = jax.eval_shape(lambda: init_train_state(cfg, data, fns, world, arrays, agent_cfg))
    ck = ckpt_lib.Checkpoints(workdir)
    try:
        state, meta = ck.restore(kind, template, step)
    finally:
        ck.close()
    return cfg, data, fns, agent_cfg, state, meta
