"""``make_model(name, cfg=None, **overrides)``: the model zoo by name.

    name               module    config         fixed
    seq2seq            Seq2Seq   Seq2SeqConfig  action_space="panoramic"
    seq2seq_lowlevel   Seq2Seq   Seq2SeqConfig  action_space="lowlevel"
    follower           Follower  FollowerConfig action_space="panoramic"
    smna               SMNA      SMNAConfig     action_space="panoramic"
    cma                CMA       CMAConfig      action_space="lowlevel" (as VLN-CE)
    cma_panoramic      CMA       CMAConfig      action_space="panoramic"

``cfg`` may be the model's config class or a plain ``AgentConfig`` (its fields are copied);
``overrides`` replace config fields. A name's fixed fields must agree with the config.
"""

from __future__ import annotations

import dataclasses

from vlnjax.models.base import Agent, AgentConfig
from vlnjax.models.cma import CMA, CMAConfig
from vlnjax.models.seq2seq import Follower, FollowerConfig, Seq2Seq, Seq2SeqConfig
from vlnjax.models.smna import SMNA, SMNAConfig

MODELS = {
    "seq2seq": (Seq2Seq, Seq2SeqConfig, {"action_space": "panoramic"}),
    "seq2seq_lowlevel": (Seq2Seq, Seq2SeqConfig, {"action_space": "lowlevel"}),
    "follower": (Follower, FollowerConfig, {"action_space": "panoramic"}),
    "smna": (SMNA, SMNAConfig, {"action_space": "panoramic"}),
    "cma": (CMA, CMAConfig, {"action_space": "lowlevel"}),
    "cma_panoramic": (CMA, CMAConfig, {"action_space": "panoramic"}),
}
MODEL_NAMES = tuple(MODELS)


def model_config(name: str, cfg: AgentConfig | None = None, **overrides) -> AgentConfig:
    """The validated config ``make_model(name, cfg, **overrides)`` would use."""
    if name not in MODELS:
        raise ValueError(f"unknown model name {name!r}; known: {', '.join(MODEL_NAMES)}")
    _, cfg_cls, fixed = MODELS[name]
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
            alt = [n for n, (m, _, fx) in MODELS.items() if m is MODELS[name][0] and fx.get(k) == fields[k]]
            hint = f"; use {alt[0]!r}" if alt else f"; {name!r} supports only {k}={v!r}"
            raise ValueError(f"model {name!r} has {k}={v!r}, but the config says {k}={fields[k]!r}{hint}")
        fields[k] = v
    if "cnn_channels" in fields:
        fields["cnn_channels"] = tuple(fields["cnn_channels"])
    if "cnn_strides" in fields:
        fields["cnn_strides"] = tuple(fields["cnn_strides"])
    return cfg_cls(**fields)


def make_model(name: str, cfg: AgentConfig | None = None, **overrides) -> Agent:
    """A Flax agent module by name (see the module docstring); raises ValueError naming bad values."""
    module_cls = MODELS[name][0] if name in MODELS else None
    cfg = model_config(name, cfg, **overrides)
    return module_cls(cfg)
