"""``TrainConfig``: one frozen dataclass for a training run; named configs; ``key=value`` overrides.

    cfg = get_config("smna_room_ht", ["model.hidden=128", "batch_size=32", "forcing=mixed", "seeds=0,1,2"])

Fields (defaults follow the SMNA paper / DESIGN 4-5 unless noted):

model           registry name (``vlnjax.models.registry.MODELS``); ``model_kwargs`` are overrides of that model's
                config (``model.<field>=value`` on the command line). ``vocab_size`` / ``max_len`` come from the data.
                ``model.dtype=bfloat16``: matrix products and activations in bfloat16, float32 parameters (master
                weights), softmaxes, logits, LSTM cell state and losses (``AgentConfig.dtype``; default float32).
dataset         synthetic dataset config name (``vlnjax.env.dataset.CONFIGS``), unless ``r2r_connectivity`` is set:
                then real R2R mode on ``r2r_tasks`` (must include ``R2R_train.json``) and, if given, ``r2r_features``
                (TSV), and ``dataset`` reads ``"real_r2r"`` (set so: config.json records which data the run used).
                ``features``: "auto" (the dataset's view features / the TSV; none if absent), "semantic" /
                "cnn" (the synthetic dataset's table of that kind: the frozen random MLP of what a view shows, or
                rendered pixels through the view CNN pretrained on objects), "none" (no visual features:
                candidates carry only angle features), "random" (noise; benchmarks only). ``appearance``: "v1" /
                "v2" overrides the synthetic dataset's (world.appearance); "" keeps it.
                ``speaker``: which speaker writes the synthetic instructions, "" (the dataset config's: v2 for small
                and r2r, v1 for tiny), "v1" (the template speaker of the earlier results) or "v2" (the grammar
                speaker, R2R-sized language); ``speaker_noise``: v2's annotator-error rate (wrong left / right and
                wrong landmark class, each at this rate; 0 for the benchmark). All are part of the dataset cache key.
max_steps       episode length limit (panoramic ~15; low-level needs ~40; the robot's 0.25 m / 15 deg steps ~60).
env             "graph" (the viewpoint graph, GraphNavEnv) or "robot" (the MJX robot, vlnjax.env.robot.RobotEnv:
                low-level models imitate the continuous teacher; panoramic models drive by waypoints);
                ``robot_layout``: its wall layout (vlnjax.env.robot.model.LAYOUTS).
forcing         which action the *training* rollout takes (labels are always the teacher's action):
                "teacher" (teacher forcing), "student" (sample from the policy), "argmax" (the policy's best
                action), "mixed" (per step and episode the teacher action with probability ``mixed_ratio``,
                else a sample), "dagger" (DAgger, ``vlnjax.train.dagger``: beta-mixed rollouts aggregated in an
                on-device buffer of ``dagger_capacity`` trajectories, training on samples of the aggregate; beta =
                ``dagger_beta * dagger_decay ** round``, a round = ``dagger_round`` iterations).
lr              Adam's learning rate; ``warmup``: linear warm-up from 0 over that many iterations; ``lr_schedule``
                "constant" or "cosine" (decays to lr / 10 at the last iteration). The large-batch recipe (issue 23)
                scales lr with the batch and warms up (docs/results.md, "Large-batch recipe").
loss            L = weight_action * CE(action) + weight_progress * MSE(progress) + weight_room * CE(room)
                (+ rl_weight * A2C when ``rl``). A term is skipped when the model does not produce it (no
                progress monitor / no room head) or its weight is 0; room CE ignores viewpoints of unknown room.
auxrn           AuxRN's auxiliary tasks (Zhu et al. 2020; ``losses.auxrn_losses``) on the agent's decision states, each
                with its weight (0 = off: no head, no parameters, no compute): ``weight_retell`` (trajectory
                retelling), ``weight_aux_progress`` (progress estimation), ``weight_angle`` (angle prediction),
                ``weight_match`` (cross-modal matching). Their heads' parameters are ``TrainState.aux``.
init_from       a pretraining workdir (``python -m experiments.pretrain_vln``): a fresh run starts from its agent
                weights (seed i from pretrained seed i mod S); "" = random initialisation.
rl              policy gradient on a *sampled* rollout (the IL rollout itself when forcing="student", else a
                second rollout), discount ``gamma``. ``rl_algo="a2c"``: advantage actor-critic with the learned
                value baseline (the model's value head):
                A2C = -mean(log pi(a_t) * (G_t - V_t)) + value_coef * 0.5 * mean((G_t - V_t)^2)
                      - entropy_coef * mean(entropy_t);
                ``rl_algo="reinforce"``: REINFORCE (Williams 1992) with a moving-average baseline b_t of the
                returns (per step t, decay ``baseline_decay``, kept in the train state):
                -mean(log pi(a_t) * (G_t - b_t)) - entropy_coef * mean(entropy_t).
                ``rl_start``: the schedule of the imitation warm-up: the RL term is off (weight 0) for the first
                ``rl_start`` iterations, then on (IL + RL, as EnvDrop trains after IL pre-training).
reward          at a step that moves (or turns): ``reward_shaping`` "distance" -> d_t - d_{t+1} (metres of geodesic
                distance to the goal gained), "sign" -> sign(d_t - d_{t+1}) (EnvDrop); at STOP: +success_reward if
                the agent is within 3 m of the goal (SR), else -success_reward; running out of steps: no bonus.
                Returns G_t are discounted to the episode end (no bootstrap).
blank_language  Thomason et al. 2019 unimodal ablation: every instruction is the single token <unk>.
blank_vision    the other one: visual features zeroed; the angle features of candidates/views are kept.
seeds           independent models trained in one program (``jax.vmap`` over seeds).
num_devices     data parallelism (``vlnjax.train.parallel``): the episode batch is sharded over this many devices
                (0 = all visible); ``mesh_seed_axis`` of them form the mesh's "seed" axis (seeds sharded over it
                when they divide it). Results do not depend on either (up to float rounding); both may change on
                resume. ``batch_size`` must divide by the number of batch shards.
scan_unroll     env steps per iteration of the rollout's ``lax.scan`` (``unroll``): a speed knob only (fewer, larger
                kernels per step on a GPU; longer compiles); the same results up to float rounding.
aug_tasks       extra R2R task files of synthetic (augmented) instructions to train on besides ``train_split``
                (e.g. ``experiments.augment``'s ``R2R_aug.json``; synthetic or real R2R mode; ``vlnjax.train.augment``).
                Schedule: the first ``aug_pretrain`` iterations draw every row from the augmented data (the
                Speaker-Follower's pretraining), later iterations a share ``aug_ratio`` of each batch (0: fine-tune on
                train only; 0.5: EnvDrop-style mixed batches). Entries with a ``feature_dropout`` field
                (environmental dropout) are seen through that entry's feature-channel mask.
select_split    the split whose SPL (mean over seeds) picks the "best" checkpoint: ``val_seen`` (default: model
                selection on a split the agent is not scored on); ``val_unseen`` only when asked (the README's
                caveat: selecting on the evaluation split inflates it). Must be one of ``eval_splits``; recorded
                in config.json, the best checkpoint's meta and ``best.json``.
eval_every, log_every, checkpoint_every: in iterations; 0 = never, except that the last iteration always logs and
                checkpoints, and evaluates unless eval_every = 0.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import sys
import typing
from typing import Any, Sequence

from vlnjax import fileio
from vlnjax.models import configs as model_configs

FORCING = ("teacher", "student", "argmax", "mixed", "dagger")
FEATURES = ("auto", "none", "random", "semantic", "cnn")
SPEAKERS = ("", "v1", "v2")  # vlnjax.env.language.speaker.VERSIONS, "" = the dataset config's
APPEARANCES = ("", "v1", "v2")  # "": the dataset config's own
REWARD_SHAPING = ("distance", "sign")
ENVS = ("graph", "robot")
ROBOT_LAYOUTS = ("capsule", "box", "nearby", "heightfield")  # vlnjax.env.robot.model.LAYOUTS
RL_ALGOS = ("a2c", "reinforce")
LR_SCHEDULES = ("constant", "cosine")
REAL_R2R = "real_r2r"  # the ``dataset`` of a real-R2R run (the files are r2r_connectivity / r2r_tasks / r2r_features)
# Fields that may differ between a checkpoint's config and the run resuming it.
RESUME_FREE = ("name", "iterations", "eval_every", "log_every", "checkpoint_every", "eval_batch_size", "num_devices",
               "mesh_seed_axis", "scan_unroll", "candidate_table")


class ConfigError(ValueError):
    """A bad config value or override; the message names the field and the value."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    name: str = "custom"
    # model
    model: str = "follower"
    model_kwargs: tuple = ()  # sorted ((field, value), ...) overrides of the model's config
    # data
    dataset: str = "small"
    features: str = "auto"
    appearance: str = ""
    r2r_connectivity: str = ""
    r2r_tasks: tuple[str, ...] = ()
    r2r_features: str = ""
    r2r_allow_asymmetric: bool = False  # accept one-sided 'unobstructed' entries as edges (counted; see r2r)
    speaker: str = ""  # "" (the dataset config's), "v1" or "v2"
    speaker_noise: float = 0.0
    train_split: str = "train"
    eval_splits: tuple[str, ...] = ("val_seen", "val_unseen")
    # environment
    max_steps: int = 15
    env: str = "graph"  # "graph" | "robot"
    robot_layout: str = "nearby"
    # optimisation (SMNA: batch 64, Adam 1e-4)
    batch_size: int = 64
    iterations: int = 10000
    lr: float = 1e-4
    warmup: int = 0  # iterations of linear learning-rate warm-up from 0 (large-batch recipes)
    lr_schedule: str = "constant"  # after the warm-up: "constant", or "cosine" (to lr / 10 at the last iteration)
    grad_clip: float = 40.0
    weight_action: float = 0.5
    weight_progress: float = 0.5
    weight_room: float = 0.2
    forcing: str = "student"
    mixed_ratio: float = 0.5
    # DAgger (forcing="dagger"; vlnjax.train.dagger)
    dagger_capacity: int = 65536  # trajectories kept on the device (per seed)
    dagger_round: int = 100  # iterations per round (beta decays once per round)
    dagger_beta: float = 1.0  # beta of round 0 (1: the first round follows the teacher)
    dagger_decay: float = 0.5  # beta_r = dagger_beta * dagger_decay ** r
    # AuxRN auxiliary tasks (losses.auxrn_losses); 0 = off
    weight_retell: float = 0.0
    weight_aux_progress: float = 0.0
    weight_angle: float = 0.0
    weight_match: float = 0.0
    aux_hidden: int = 128  # width of the AuxRN heads (the retelling decoder, the matching MLP)
    # fine-tuning from vision-language pretraining (experiments.pretrain_vln)
    init_from: str = ""
    # reinforcement learning (A2C)
    rl: bool = False
    rl_algo: str = "a2c"  # "a2c" | "reinforce"
    rl_start: int = 0  # imitation-only warm-up iterations before the RL term turns on
    baseline_decay: float = 0.99  # REINFORCE's moving-average baseline
    rl_weight: float = 1.0
    entropy_coef: float = 0.01
    value_coef: float = 0.5
    gamma: float = 0.9
    success_reward: float = 3.0
    reward_shaping: str = "distance"
    # ablations
    blank_language: bool = False
    blank_vision: bool = False
    # schedule / evaluation
    eval_every: int = 1000
    log_every: int = 100
    checkpoint_every: int = 1000
    eval_batch_size: int = 256
    decode: str = "greedy"
    select_split: str = "val_seen"  # the split whose SPL picks the best checkpoint
    seeds: tuple[int, ...] = (0,)
    # devices (data parallelism, vlnjax.train.parallel)
    num_devices: int = 0  # 0 = all of jax.devices()
    mesh_seed_axis: int = 1
    scan_unroll: int = 1  # lax.scan unroll of the rollout (speed only)
    candidate_table: bool = True  # candidate-major [H, V, K, F] feature table on the device (speed only)
    image_size: int = 16  # pixels mode (model.obs_mode=pixels): rendered views are image_size x image_size RGB-D
    # augmented training data (vlnjax.train.augment; none by default)
    aug_tasks: tuple[str, ...] = ()
    aug_ratio: float = 0.5  # share of each batch from aug_tasks after the first aug_pretrain iterations
    aug_pretrain: int = 0  # iterations at the start that train on aug_tasks only

    def __post_init__(self):
        if self.r2r_connectivity and self.dataset != REAL_R2R:  # no synthetic dataset is read in real-R2R mode
            object.__setattr__(self, "dataset", REAL_R2R)
        _validate(self)

    # -- derived -----------------------------------------------------------------------------

    @property
    def real_r2r(self) -> bool:
        return bool(self.r2r_connectivity)

    @property
    def num_seeds(self) -> int:
        return len(self.seeds)

    def agent_config(self, vocab_size: int = 1000, max_len: int = 80):
        """The model's validated config (``vlnjax.models.configs.model_config``) for a vocabulary."""
        kw = dict(self.model_kwargs)
        kw.update(vocab_size=int(vocab_size), max_len=int(max_len))
        return model_configs.model_config(self.model, **kw)

    @property
    def action_space(self) -> str:
        return self.agent_config().action_space

    # -- (de)serialisation -------------------------------------------------------------------

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["model_kwargs"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.model_kwargs}
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict, source: str = "config") -> "TrainConfig":
        if not isinstance(d, dict):
            raise ConfigError(f"{source}: expected a JSON object of TrainConfig fields, got {type(d).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ConfigError(f"{source}: unknown TrainConfig field(s) {unknown}")
        kw = {}
        for k, v in d.items():
            if k == "model_kwargs":
                if not isinstance(v, dict):
                    raise ConfigError(f"{source}: field 'model_kwargs' must be an object, got {v!r}")
                kw[k] = _freeze_kwargs({a: tuple(b) if isinstance(b, list) else b for a, b in v.items()})
            elif isinstance(v, list):
                kw[k] = tuple(v)
            else:
                kw[k] = v
        return cls(**kw)  # __post_init__ re-validates every value


def _freeze_kwargs(kw: dict) -> tuple:
    return tuple(sorted(kw.items()))


# ----------------------------------------------------------------------------- validation


def _suggest(name: str, options) -> str:
    close = difflib.get_close_matches(name, list(options), n=3)
    return f" (did you mean {', '.join(map(repr, close))}?)" if close else ""


def _validate(c: TrainConfig) -> None:
    def choice(field, options):
        v = getattr(c, field)
        if v not in options:
            raise ConfigError(f"TrainConfig.{field}={v!r} is not one of {list(options)}{_suggest(str(v), options)}")

    def positive(field, allow_zero=False):
        v = getattr(c, field)
        if not isinstance(v, int) or isinstance(v, bool) or v < (0 if allow_zero else 1):
            kind = "non-negative" if allow_zero else "positive"
            raise ConfigError(f"TrainConfig.{field} must be a {kind} int, got {v!r}")

    def nonneg(field):
        v = getattr(c, field)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not v >= 0:
            raise ConfigError(f"TrainConfig.{field} must be a number >= 0, got {v!r}")

    choice("forcing", FORCING)
    choice("env", ENVS)
    choice("robot_layout", ROBOT_LAYOUTS)
    choice("features", FEATURES)
    choice("speaker", SPEAKERS)
    if not isinstance(c.speaker_noise, (int, float)) or isinstance(c.speaker_noise, bool) or not 0.0 <= c.speaker_noise <= 1.0:
        raise ConfigError(f"TrainConfig.speaker_noise must be in [0, 1], got {c.speaker_noise!r}")
    choice("appearance", APPEARANCES)
    choice("reward_shaping", REWARD_SHAPING)
    choice("rl_algo", RL_ALGOS)
    choice("lr_schedule", LR_SCHEDULES)
    positive("warmup", allow_zero=True)
    positive("rl_start", allow_zero=True)
    if not isinstance(c.baseline_decay, (int, float)) or not 0.0 <= c.baseline_decay < 1.0:
        raise ConfigError(f"TrainConfig.baseline_decay must be in [0, 1), got {c.baseline_decay!r}")
    for f in ("max_steps", "batch_size", "iterations", "eval_batch_size"):
        positive(f)
    for f in ("eval_every", "log_every", "checkpoint_every", "num_devices"):
        positive(f, allow_zero=True)
    positive("mesh_seed_axis")
    positive("scan_unroll")
    positive("image_size")
    for f in ("lr", "grad_clip", "weight_action", "weight_progress", "weight_room", "rl_weight", "entropy_coef",
              "value_coef", "success_reward", "weight_retell", "weight_aux_progress", "weight_angle", "weight_match"):
        nonneg(f)
    positive("aux_hidden")
    positive("dagger_capacity")
    positive("dagger_round")
    for f in ("dagger_beta", "dagger_decay"):
        v = getattr(c, f)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not 0.0 <= v <= 1.0:
            raise ConfigError(f"TrainConfig.{f} must be in [0, 1], got {v!r}")
    if c.forcing == "dagger" and c.dagger_capacity < c.batch_size:
        raise ConfigError(f"TrainConfig.dagger_capacity={c.dagger_capacity} must hold at least one batch "
                          f"(batch_size={c.batch_size})")
    if c.weight_match > 0 and c.batch_size < 2:
        raise ConfigError("TrainConfig.weight_match > 0 pairs each trajectory with another episode's instruction: "
                          f"batch_size must be >= 2, got {c.batch_size}")
    if not isinstance(c.init_from, str):
        raise ConfigError(f"TrainConfig.init_from must be a path (str), got {c.init_from!r}")
    if not isinstance(c.mixed_ratio, (int, float)) or not 0.0 <= c.mixed_ratio <= 1.0:
        raise ConfigError(f"TrainConfig.mixed_ratio must be in [0, 1], got {c.mixed_ratio!r}")
    if not isinstance(c.gamma, (int, float)) or not 0.0 <= c.gamma <= 1.0:
        raise ConfigError(f"TrainConfig.gamma must be in [0, 1], got {c.gamma!r}")
    for f in ("rl", "blank_language", "blank_vision", "r2r_allow_asymmetric"):
        if not isinstance(getattr(c, f), bool):
            raise ConfigError(f"TrainConfig.{f} must be true/false, got {getattr(c, f)!r}")
    if not c.seeds or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in c.seeds):
        raise ConfigError(f"TrainConfig.seeds must be a non-empty list of non-negative ints, got {c.seeds!r}")
    if len(set(c.seeds)) != len(c.seeds):
        raise ConfigError(f"TrainConfig.seeds has duplicates: {c.seeds!r} (duplicate seeds train identical models)")
    positive("aug_pretrain", allow_zero=True)
    if not isinstance(c.aug_ratio, (int, float)) or isinstance(c.aug_ratio, bool) or not 0.0 <= c.aug_ratio <= 1.0:
        raise ConfigError(f"TrainConfig.aug_ratio must be in [0, 1], got {c.aug_ratio!r}")
    if c.aug_pretrain and not c.aug_tasks:
        raise ConfigError(f"TrainConfig.aug_pretrain={c.aug_pretrain} needs aug_tasks (the augmented task files)")
    if c.aug_tasks and c.model == "speaker":
        raise ConfigError("TrainConfig.aug_tasks: the neural speaker trains on the benchmark's own instructions; "
                          "augmented instructions are for the follower (drop aug_tasks)")
    if not c.eval_splits:
        raise ConfigError(f"TrainConfig.eval_splits must name at least one split, got {c.eval_splits!r}")
    if c.select_split not in c.eval_splits:
        raise ConfigError(
            f"TrainConfig.select_split={c.select_split!r} (the split whose SPL picks the best checkpoint) is not one "
            f"of eval_splits={list(c.eval_splits)}: add it to eval_splits, or choose select_split from them "
            f"(select_split=val_unseen selects the model on the split it is scored on)")
    # data source (the synthetic dataset's name and the decoder's are checked where they are built:
    # ``vlnjax.train.train.check_config``)
    if c.real_r2r:
        if not c.r2r_tasks:
            raise ConfigError("TrainConfig.r2r_connectivity is set (real R2R mode) but r2r_tasks is empty: give the "
                              "R2R_<split>.json files, e.g. r2r_tasks=R2R_train.json,R2R_val_unseen.json")
        if c.speaker or c.speaker_noise:
            raise ConfigError("TrainConfig.speaker / speaker_noise choose the synthetic speaker; real R2R mode reads "
                              "its instructions from r2r_tasks")
        if c.features in ("semantic", "cnn") or c.appearance:
            raise ConfigError(f"TrainConfig.features={c.features!r} / appearance={c.appearance!r} describe the "
                              f"synthetic houses; real R2R mode takes its features from r2r_features (features=auto)")
    elif c.r2r_tasks or c.r2r_features or c.r2r_allow_asymmetric:
        raise ConfigError("TrainConfig.r2r_tasks / r2r_features / r2r_allow_asymmetric need r2r_connectivity "
                          "(real R2R mode)")
    # model
    if c.model not in model_configs.MODEL_CONFIGS:
        raise ConfigError(f"TrainConfig.model={c.model!r} is not a registered model {list(model_configs.MODEL_NAMES)}"
                          f"{_suggest(c.model, model_configs.MODEL_CONFIGS)}")
    cfg_cls = model_configs.MODEL_CONFIGS[c.model][0]
    fields = {f.name for f in dataclasses.fields(cfg_cls)}
    for k, _ in c.model_kwargs:
        if k in ("vocab_size", "max_len"):
            raise ConfigError(f"model.{k} is set from the data (vocabulary / token length), not by the config")
        if k not in fields:
            raise ConfigError(f"model.{k}: {cfg_cls.__name__} (model {c.model!r}) has no field {k!r}"
                              f"{_suggest(k, fields)}")
    try:
        agent = c.agent_config()
    except ValueError as e:
        raise ConfigError(f"model {c.model!r} with model_kwargs {dict(c.model_kwargs)}: {e}") from None
    # combinations
    no_vision = c.features == "none" or (c.real_r2r and not c.r2r_features and c.features == "auto")
    if agent.action_space == "lowlevel" and no_vision:
        why = "features=none" if c.features == "none" else "real R2R mode without r2r_features"
        raise ConfigError(
            f"model {c.model!r} uses the low-level action space, which sees only the current view; {why} (the "
            f"no-visual-features mode, panoramic-only: candidates carry only angle features) leaves it blind. "
            f"Use a panoramic model or give visual features")
    if agent.action_space == "lowlevel" and c.max_steps < 10:
        raise ConfigError(f"max_steps={c.max_steps} is too short for the low-level action space (turns and tilts "
                          f"each spend a step; use ~40)")


# ----------------------------------------------------------------------------- named configs

# The recipe that learns on these benchmarks (docs/results.md): Adam at 1e-3 and mixed forcing (per step the teacher's
# action with probability 1/2, else a sample: DAgger-like). The SMNA paper's 1e-4 with pure student forcing did not
# learn to stop within a single GPU call's iterations. TrainConfig's own defaults stay the paper's.
_BASE = TrainConfig(lr=1e-3, forcing="mixed")
TINY_MODEL = dict(word_embed=16, hidden=32, img_proj=32, action_embed=16, room_hidden=16, dropout=0.0)


def _cfg(name, model, **kw) -> TrainConfig:
    mk = kw.pop("model_kwargs", {})
    return dataclasses.replace(_BASE, name=name, model=model, model_kwargs=_freeze_kwargs(mk), **kw)


_NAMED = [
    # Anderson et al. 2018 on panoramic actions, and its original low-level form.
    _cfg("seq2seq", "seq2seq"),
    _cfg("seq2seq_lowlevel", "seq2seq_lowlevel", max_steps=40),
    # Speaker-Follower follower (Fried et al. 2018): panoramic attention.
    _cfg("follower", "follower"),
    # The follower trained with IL + A2C (EnvDrop-style: teacher-forced IL, sampled RL rollout).
    _cfg("follower_rl", "follower", forcing="teacher", rl=True, weight_action=0.2),
    # Imitation warm-up, then IL + REINFORCE with a moving-average baseline (Williams 1992).
    _cfg("follower_reinforce", "follower", forcing="teacher", rl=True, rl_algo="reinforce", rl_start=2000,
         weight_action=0.2),
    # Self-Monitoring agent (Ma et al. 2019) with the progress monitor, and the room-classification variants.
    _cfg("smna", "smna"),
    _cfg("smna_room_ht", "smna", model_kwargs={"room_head": "ht"}),
    _cfg("smna_room_img", "smna", model_kwargs={"room_head": "img"}),
    _cfg("smna_room_img_ht", "smna", model_kwargs={"room_head": "img+ht"}),
    # CMA (Krantz et al. 2020): low-level actions as VLN-CE (mixed forcing = its DAgger mixing); and panoramic.
    _cfg("cma", "cma", max_steps=40),
    _cfg("cma_panoramic", "cma_panoramic"),
    # The recurrent cross-modal transformer (after Hong et al. 2021); transformers want a smaller step than the LSTMs.
    _cfg("vlnbert", "vlnbert", lr=2e-4),
    # The same low-level agents on the MJX robot (VLN-CE's setting): 0.25 m / 15 deg actions executed by the
    # controller on the physics, imitation of the continuous teacher with mixed (DAgger-like) forcing.
    _cfg("seq2seq_robot", "seq2seq_lowlevel", env="robot", max_steps=60),
    _cfg("cma_robot", "cma", env="robot", max_steps=60),
    # The Speaker-Follower's neural speaker (vlnjax.models.neural_speaker): route -> instruction, teacher forcing on
    # the train instructions; evaluated by BLEU-4 (vlnjax.train.neural_speaker).
    _cfg("speaker", "speaker", forcing="teacher"),
]


def tiny(cfg: TrainConfig) -> TrainConfig:
    """Test-sized variant: the ``tiny`` dataset, hidden 32, batch 8, a handful of iterations."""
    mk = dict(cfg.model_kwargs)
    mk.update(TINY_MODEL)
    if cfg.model.startswith("cma"):
        mk["depth_proj"] = 16
    if cfg.model == "vlnbert":
        mk.update(layers=1, text_layers=1, heads=2)
    steps = {"max_steps": 12} if cfg.env == "robot" else {}  # physics steps are the cost of a tiny robot run
    return dataclasses.replace(
        cfg, name=cfg.name + "_tiny", dataset="tiny", model_kwargs=_freeze_kwargs(mk), batch_size=8, iterations=20,
        **steps,
        eval_every=10, log_every=5, checkpoint_every=10, eval_batch_size=64, rl_start=min(cfg.rl_start, 5))


CONFIGS: dict[str, TrainConfig] = {c.name: c for c in _NAMED}
CONFIGS.update({tiny(c).name: tiny(c) for c in _NAMED})
# The reference Self-Monitoring training of each synthetic benchmark, by the benchmark's name (the "`r2r` config" of
# the targets: hidden 512, batch 64, 20,000 iterations; the base of ``room_aux --config r2r``, which swaps the room
# head per variant). No _tiny variants: ``smna_tiny`` is that.
CONFIGS.update({c.name: c for c in (_cfg("r2r", "smna", dataset="r2r", iterations=20000),
                                    _cfg("small", "smna", dataset="small"))})
CONFIG_NAMES = tuple(CONFIGS)


def get_config(name: str, overrides: Sequence[str] = ()) -> TrainConfig:
    """A named config with ``key=value`` overrides applied (see ``apply_overrides``)."""
    if name not in CONFIGS:
        raise ConfigError(f"unknown config {name!r}{_suggest(name, CONFIGS)}; known: {', '.join(CONFIG_NAMES)}")
    return apply_overrides(CONFIGS[name], overrides)


# ----------------------------------------------------------------------------- overrides


def _parse_bool(text: str, where: str) -> bool:
    t = text.strip().lower()
    if t in ("1", "true", "yes", "on"):
        return True
    if t in ("0", "false", "no", "off"):
        return False
    raise ConfigError(f"{where}: expected true/false, got {text!r}")


def _parse_scalar_guess(text: str):
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def parse_value(text: str, typ, where: str) -> Any:
    """Parse ``text`` as a value of the annotation ``typ`` (int, float, bool, str, Optional[X], tuple[X, ...])."""
    origin = typing.get_origin(typ)
    args = typing.get_args(typ)
    if origin is typing.Union or (origin is not None and str(origin) == "<class 'types.UnionType'>"):
        if type(None) in args and text.strip().lower() in ("none", "null", ""):
            return None
        rest = [a for a in args if a is not type(None)]
        errs = []
        for a in rest:
            try:
                return parse_value(text, a, where)
            except ConfigError as e:
                errs.append(str(e))
        raise ConfigError(errs[0] if errs else f"{where}: cannot parse {text!r}")
    if typ is tuple or origin is tuple:
        items = [s.strip() for s in text.split(",") if s.strip()] if text.strip() else []
        if args and args[0] is not Ellipsis:
            return tuple(parse_value(s, args[0], where) for s in items)
        return tuple(_parse_scalar_guess(s) for s in items)
    if typ is bool:
        return _parse_bool(text, where)
    if typ is int:
        try:
            return int(text)
        except ValueError:
            raise ConfigError(f"{where}: expected an integer, got {text!r}") from None
    if typ is float:
        try:
            return float(text)
        except ValueError:
            raise ConfigError(f"{where}: expected a number, got {text!r}") from None
    if typ is str:
        return text
    return _parse_scalar_guess(text)


def cli_overrides(positional: Sequence[str], deprecated: Sequence[str] = (), flag: str = "--set") -> list[str]:
    """The one override syntax of every CLI: trailing ``key=value`` arguments. ``deprecated``: the values of an old
    flag (``--set`` / ``-o``) that still works, with a note; both lists are checked for ``key=value`` form."""
    out = list(deprecated) + list(positional)
    if deprecated:
        print(f"note: {flag} is deprecated; give overrides as trailing key=value arguments", file=sys.stderr)
    for ov in out:
        if "=" not in ov:
            raise ConfigError(f"override {ov!r}: expected key=value (e.g. batch_size=32 or model.hidden=128)")
    return out


def apply_overrides(cfg: TrainConfig, overrides: Sequence[str]) -> TrainConfig:
    """Apply ``key=value`` strings: any TrainConfig field, or ``model.<field>`` of the model's config.

    ``model=<name>`` is applied first (so ``model.<field>`` is checked against the new model). Errors name the
    override, the field and the value (with suggestions for misspelt names).
    """
    if isinstance(overrides, str):
        overrides = [overrides]
    top: dict[str, str] = {}
    nested: dict[str, str] = {}
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    for ov in overrides:
        if "=" not in ov:
            raise ConfigError(f"override {ov!r}: expected key=value (e.g. batch_size=32 or model.hidden=128)")
        key, value = ov.split("=", 1)
        key = key.strip()
        if key.startswith("model."):
            nested[key[len("model."):]] = value
        elif key == "model_kwargs":
            raise ConfigError(f"override {ov!r}: set model fields one by one as model.<field>=value")
        elif key in names:
            top[key] = value
        else:
            raise ConfigError(f"override {ov!r}: TrainConfig has no field {key!r}{_suggest(key, names | {'model.'})}"
                              f" (fields: {', '.join(sorted(names - {'model_kwargs'}))}; "
                              f"model fields as model.<field>)")
    hints = typing.get_type_hints(TrainConfig)
    kw = {k: parse_value(v, hints[k], f"override {k}={v}") for k, v in top.items()}
    model = kw.get("model", cfg.model)
    if model not in model_configs.MODEL_CONFIGS:
        raise ConfigError(f"override model={model}: not a registered model {list(model_configs.MODEL_NAMES)}"
                          f"{_suggest(model, model_configs.MODEL_CONFIGS)}")
    cfg_cls = model_configs.MODEL_CONFIGS[model][0]
    mhints = typing.get_type_hints(cfg_cls)
    mk = dict(cfg.model_kwargs)
    for k, v in nested.items():
        if k not in mhints:
            raise ConfigError(f"override model.{k}={v}: {cfg_cls.__name__} (model {model!r}) has no field {k!r}"
                              f"{_suggest(k, mhints)} (fields: {', '.join(sorted(mhints))})")
        mk[k] = parse_value(v, mhints[k], f"override model.{k}={v}")
    kw["model_kwargs"] = _freeze_kwargs(mk)
    return dataclasses.replace(cfg, **kw)


def check_resume(saved: TrainConfig, current: TrainConfig, where: str = "checkpoint") -> None:
    """Raise ConfigError listing the fields (other than RESUME_FREE) in which two configs differ."""
    a, b = saved.to_dict(), current.to_dict()
    diff = [k for k in a if k not in RESUME_FREE and a[k] != b.get(k)]
    if diff:
        lines = "; ".join(f"{k}: checkpoint {a[k]!r} vs now {b[k]!r}" for k in diff)
        raise ConfigError(f"{where} was written by another config ({saved.name!r}; differs in {lines}). "
                          f"Use another workdir, or the same config (only {', '.join(RESUME_FREE)} may change)")


def load_config_json(path) -> TrainConfig:
    return TrainConfig.from_dict(fileio.read_json(path, "config file", error=ConfigError), str(path))
