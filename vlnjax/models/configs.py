"""The models' configurations: frozen dataclasses with no model code, so that run configs
(``vlnjax.train.configs``) can name, override and validate them without importing Flax modules.

    AgentConfig      fields shared by every agent (sizes, dropout, action space, observation mode, room head)
    Seq2SeqConfig    Seq2Seq + attention (Anderson et al. 2018)    FollowerConfig   Speaker-Follower follower
    SMNAConfig       Self-Monitoring agent (Ma et al. 2019)        CMAConfig        CMA (Krantz et al. 2020)
    VLNBertConfig    recurrent cross-modal transformer (Hong et al. 2021)
    NeuralSpeakerConfig  the Speaker-Follower neural speaker (route -> instruction; not an agent: no actions)
    MODEL_CONFIGS    registry name -> (config class, fixed fields); ``model_config(name, **overrides)``
"""

from __future__ import annotations

import dataclasses
from typing import Optional

from vlnjax.env import constants as C
from vlnjax.env.api import CANDIDATE_FIELDS, PANORAMA_FIELDS, PIXEL_FIELDS

ACTION_SPACES = ("panoramic", "lowlevel")
OBS_MODES = ("features", "pixels")
ROOM_HEAD_INPUTS = (None, "ht", "img", "img+ht")
ATTENTION_KINDS = ("additive", "general", "dot")
VISUAL_INPUTS = (None, "view", "pano_mean")
DTYPES = ("float32", "bfloat16")
NUM_LOWLEVEL_ACTIONS = C.NUM_LOWLEVEL_ACTIONS


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    """Fields shared by every agent. Reference sizes (SMNA paper): words 256, hidden 512, image 1024."""

    vocab_size: int = 1000  # set from the tokenizer (R2R train vocabulary ~ 1k words)
    max_len: int = 80  # longest instruction (tokens); the progress monitor's alpha is padded to it
    word_embed: int = 256
    hidden: int = 512
    img_proj: int = 1024  # size of g(v) / projected visual features
    action_embed: int = 64  # embedding of the previous action feature
    bidirectional: bool = True
    dropout: float = 0.5
    attention: str = "additive"  # word attention kind: additive | general | dot
    action_space: str = "panoramic"
    obs_mode: str = "features"
    room_head: Optional[str] = None  # None | "ht" | "img" | "img+ht"
    room_hidden: int = 256
    num_rooms: int = C.NUM_ROOM_TYPES
    cnn_channels: tuple = (32, 64, 64)  # pixels mode
    cnn_strides: tuple = (2, 2, 2)
    cnn_out: int = 256
    depth_scale: float = 10.0  # metres -> network input
    # compute dtype: "bfloat16" runs the matrix products and activations in bfloat16 with float32 parameters (master
    # weights, their gradients summed in float32), float32 softmaxes, logits, LSTM cell state and losses
    dtype: str = "float32"
    encoder_unroll: int = 1  # lax.scan unroll of the instruction encoder's recurrence (speed only)

    def __post_init__(self):
        name = type(self).__name__
        for f in ("vocab_size", "max_len", "word_embed", "hidden", "img_proj", "action_embed", "room_hidden",
                  "num_rooms", "cnn_out", "encoder_unroll"):
            v = getattr(self, f)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}.{f} must be a positive int, got {v!r}")
        if self.vocab_size < 2:
            raise ValueError(f"{name}.vocab_size must be >= 2 (token 0 is padding), got {self.vocab_size}")
        if self.action_space not in ACTION_SPACES:
            raise ValueError(f"{name}.action_space must be one of {ACTION_SPACES}, got {self.action_space!r}")
        if self.obs_mode not in OBS_MODES:
            raise ValueError(f"{name}.obs_mode must be one of {OBS_MODES}, got {self.obs_mode!r}")
        if self.room_head not in ROOM_HEAD_INPUTS:
            raise ValueError(f"{name}.room_head must be one of {ROOM_HEAD_INPUTS}, got {self.room_head!r}")
        if self.attention not in ATTENTION_KINDS:
            raise ValueError(f"{name}.attention must be one of {ATTENTION_KINDS}, got {self.attention!r}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"{name}.dropout must be in [0, 1), got {self.dropout!r}")
        if self.bidirectional and self.hidden % 2:
            raise ValueError(f"{name}.hidden must be even for a BiLSTM encoder, got {self.hidden}")
        if len(self.cnn_channels) != len(self.cnn_strides) or not self.cnn_channels:
            raise ValueError(
                f"{name}.cnn_channels {self.cnn_channels!r} and cnn_strides {self.cnn_strides!r} must be "
                f"non-empty and of equal length"
            )
        if self.depth_scale <= 0:
            raise ValueError(f"{name}.depth_scale must be > 0, got {self.depth_scale!r}")
        if self.dtype not in DTYPES:
            raise ValueError(f"{name}.dtype must be one of {DTYPES}, got {self.dtype!r}")

    def required_obs(self) -> tuple:
        """Obs fields this configuration reads (each model's config overrides this)."""
        raise TypeError(f"{type(self).__name__} must define required_obs(); use a model's own config class")

    def _pixels(self, fields) -> tuple:
        if self.obs_mode == "features":
            return tuple(fields)
        return tuple(PIXEL_FIELDS.get(f, f) for f in fields)


@dataclasses.dataclass(frozen=True)
class Seq2SeqConfig(AgentConfig):
    visual_input: Optional[str] = None  # None: "view" for low-level, "pano_mean" for panoramic

    def __post_init__(self):
        super().__post_init__()
        if self.visual_input not in VISUAL_INPUTS:
            raise ValueError(f"Seq2SeqConfig.visual_input must be one of {VISUAL_INPUTS}, got {self.visual_input!r}")

    @property
    def visual(self) -> str:
        if self.visual_input is not None:
            return self.visual_input
        return "view" if self.action_space == "lowlevel" else "pano_mean"

    def required_obs(self) -> tuple:
        vis = ("view_feat",) if self.visual == "view" else PANORAMA_FIELDS
        cand = CANDIDATE_FIELDS if self.action_space == "panoramic" else ()
        return self._pixels(cand + vis)


@dataclasses.dataclass(frozen=True)
class FollowerConfig(AgentConfig):
    pano_attention: str = "additive"  # attention over the 36 views

    def __post_init__(self):
        super().__post_init__()
        if self.action_space != "panoramic":
            raise ValueError(
                f"the follower uses the panoramic action space; got action_space={self.action_space!r} "
                f"(use 'seq2seq_lowlevel' or 'cma' for low-level actions)"
            )
        if self.pano_attention not in ("additive", "dot"):
            # 'general' would need the (runtime) view feature size; 'dot' needs hidden == view size.
            raise ValueError(f"FollowerConfig.pano_attention must be 'additive' or 'dot', got {self.pano_attention!r}")

    def required_obs(self) -> tuple:
        return self._pixels(CANDIDATE_FIELDS + PANORAMA_FIELDS)


@dataclasses.dataclass(frozen=True)
class SMNAConfig(AgentConfig):
    attention: str = "general"  # the paper's grounding is bilinear: (W h)^T x
    progress_monitor: bool = True
    text_pe: bool = True  # add the sinusoidal positional encoding to the word states before textual grounding

    def __post_init__(self):
        super().__post_init__()
        if self.action_space != "panoramic":
            raise ValueError(
                f"SMNA scores navigable candidates (panoramic action space); got action_space={self.action_space!r}"
            )

    def required_obs(self) -> tuple:
        return self._pixels(CANDIDATE_FIELDS)


@dataclasses.dataclass(frozen=True)
class CMAConfig(AgentConfig):
    # VLN-CE sizes for the visual side (rgb 256, depth 128, action 32); words/hidden as elsewhere.
    img_proj: int = 256
    depth_proj: int = 128
    action_embed: int = 32
    attention: str = "general"
    action_space: str = "lowlevel"

    def __post_init__(self):
        super().__post_init__()
        if not isinstance(self.depth_proj, int) or self.depth_proj < 1:
            raise ValueError(f"CMAConfig.depth_proj must be a positive int, got {self.depth_proj!r}")

    def required_obs(self) -> tuple:
        if self.obs_mode == "pixels":
            return ("view_pixels",) if self.action_space == "lowlevel" else ("cand_pixels", "cand_angle", "cand_mask")
        return PANORAMA_FIELDS + (CANDIDATE_FIELDS if self.action_space == "panoramic" else ())


@dataclasses.dataclass(frozen=True)
class VLNBertConfig(AgentConfig):
    """The recurrent cross-modal transformer (``vlnjax.models.vlnbert``). Reference size: hidden 768, 4 cross-modal
    layers, 12 heads (Hong et al. 2021 use BERT-base's width); the word embedding is ``hidden`` wide
    (``word_embed`` and ``img_proj`` are unused)."""

    hidden: int = 768
    layers: int = 4  # cross-modal layers per step
    text_layers: int = 4  # instruction encoder (self-attention) layers, run once per episode
    heads: int = 12
    dropout: float = 0.1
    progress_monitor: bool = False  # a progress head tanh(W s_t) (progress loss and progress decoding)

    def __post_init__(self):
        super().__post_init__()
        for f in ("layers", "heads"):
            v = getattr(self, f)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"VLNBertConfig.{f} must be a positive int, got {v!r}")
        if not isinstance(self.text_layers, int) or isinstance(self.text_layers, bool) or self.text_layers < 0:
            raise ValueError(f"VLNBertConfig.text_layers must be an int >= 0, got {self.text_layers!r}")
        if self.hidden % self.heads:
            raise ValueError(f"VLNBertConfig.hidden={self.hidden} must be divisible by heads={self.heads}")
        if self.action_space != "panoramic":
            raise ValueError(f"VLNBert scores navigable candidates (panoramic action space); got "
                             f"action_space={self.action_space!r}")

    def required_obs(self) -> tuple:
        return self._pixels(CANDIDATE_FIELDS)


@dataclasses.dataclass(frozen=True)
class NeuralSpeakerConfig(AgentConfig):
    """The neural speaker (Fried et al. 2018; ``vlnjax.models.neural_speaker``): encodes a route's panoramas and
    actions, decodes an instruction word by word. ``word_embed`` / ``hidden`` / ``img_proj`` / ``dropout`` /
    ``attention`` (the decoder's attention over the route) as for the agents; ``bidirectional``: the route
    encoder's LSTM. ``decode_len``: the most tokens a decoded instruction has, ``<eos>`` included (<= max_len)."""

    dropout: float = 0.3
    decode_len: int = 64

    def __post_init__(self):
        super().__post_init__()
        if self.obs_mode != "features":
            raise ValueError(f"NeuralSpeakerConfig.obs_mode: the neural speaker reads view features; got "
                             f"{self.obs_mode!r}")
        if self.room_head is not None:
            raise ValueError(f"NeuralSpeakerConfig.room_head: the neural speaker has no room head; got "
                             f"{self.room_head!r}")
        if not isinstance(self.decode_len, int) or not 2 <= self.decode_len <= self.max_len:
            raise ValueError(f"NeuralSpeakerConfig.decode_len must be an int in [2, max_len={self.max_len}], got "
                             f"{self.decode_len!r}")

    def required_obs(self) -> tuple:
        return CANDIDATE_FIELDS + PANORAMA_FIELDS


MODEL_CONFIGS = {
    "seq2seq": (Seq2SeqConfig, {"action_space": "panoramic"}),
    "seq2seq_lowlevel": (Seq2SeqConfig, {"action_space": "lowlevel"}),
    "follower": (FollowerConfig, {"action_space": "panoramic"}),
    "smna": (SMNAConfig, {"action_space": "panoramic"}),
    "cma": (CMAConfig, {"action_space": "lowlevel"}),
    "cma_panoramic": (CMAConfig, {"action_space": "panoramic"}),
    "vlnbert": (VLNBertConfig, {"action_space": "panoramic"}),
    "speaker": (NeuralSpeakerConfig, {"action_space": "panoramic"}),
}
MODEL_NAMES = tuple(MODEL_CONFIGS)


def model_config(name: str, cfg: AgentConfig | None = None, **overrides) -> AgentConfig:
    """The validated config ``make_model(name, cfg, **overrides)`` would use."""
    if name not in MODEL_CONFIGS:
        raise ValueError(f"unknown model name {name!r}; known: {', '.join(MODEL_NAMES)}")
    cfg_cls, fixed = MODEL_CONFIGS[name]
    if cfg is None:
        fields = {}
    elif type(cfg) is cfg_cls:
        fields = dataclasses.asdict(cfg)
    elif type(cfg) is AgentConfig:
        fields = dataclasses.asdict(cfg)
        # a plain AgentConfig carries the shared defaults; keep this model's own defaults where untouched
        base = AgentConfig()
        fields = {k: v for k, v in fields.items() if v != getattr(base, k)}
    else:
        raise ValueError(
            f"make_model({name!r}) needs a {cfg_cls.__name__} (or AgentConfig), got {type(cfg).__name__}"
        )
    known = {f.name for f in dataclasses.fields(cfg_cls)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"make_model({name!r}): unknown config field(s) {unknown} for {cfg_cls.__name__}")
    fields.update(overrides)
    for k, v in fixed.items():
        if k in fields and fields[k] != v:
            alt = [n for n, (c, fx) in MODEL_CONFIGS.items() if c is cfg_cls and fx.get(k) == fields[k]]
            hint = f"; use {alt[0]!r}" if alt else f"; {name!r} supports only {k}={v!r}"
            raise ValueError(f"model {name!r} has {k}={v!r}, but the config says {k}={fields[k]!r}{hint}")
        fields[k] = v
    if "cnn_channels" in fields:
        fields["cnn_channels"] = tuple(fields["cnn_channels"])
    if "cnn_strides" in fields:
        fields["cnn_strides"] = tuple(fields["cnn_strides"])
    return cfg_cls(**fields)
