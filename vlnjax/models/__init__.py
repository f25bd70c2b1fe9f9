"""Flax agents (pure init/apply) sharing one per-step interface; see ``vlnjax.models.base``.

    from vlnjax import models
    model = models.make_model("smna", vocab_size=V, room_head="img")
    params = model.init(key, tokens, obs)["params"]
    ctx, carry = model.apply({"params": params}, tokens, method="encode")
    paf = model.apply({"params": params}, obs, jnp.full((B,), models.START), method="action_feature")
    carry, out = model.apply({"params": params}, carry, ctx, obs, paf, method="step")
    paf = model.apply({"params": params}, obs, action, method="action_feature")   # for the next step
"""

from vlnjax.models.base import (
    NUM_LOWLEVEL_ACTIONS,
    START,
    Agent,
    AgentConfig,
    AgentFns,
    Ctx,
    Obs,
    StepOut,
    functional,
    param_count,
)
from vlnjax.models.cma import CMA, CMAConfig
from vlnjax.models.layers import (
    NEG_INF,
    Attention,
    ConvEncoder,
    InstructionEncoder,
    RoomHead,
)
from vlnjax.models.registry import MODEL_NAMES, MODELS, make_model, model_config
from vlnjax.models.seq2seq import Follower, FollowerConfig, Seq2Seq, Seq2SeqConfig
from vlnjax.models.smna import SMNA, SMNAConfig
from vlnjax.models.vlnbert import VLNBert
from vlnjax.models.configs import VLNBertConfig

__all__ = [
    "NUM_LOWLEVEL_ACTIONS", "START", "Agent", "AgentConfig", "AgentFns", "Ctx", "Obs", "StepOut", "functional",
    "param_count", "CMA", "CMAConfig", "NEG_INF", "Attention", "ConvEncoder", "InstructionEncoder",
    "RoomHead", "MODEL_NAMES", "MODELS", "make_model", "model_config", "Follower", "FollowerConfig", "Seq2Seq",
    "Seq2SeqConfig", "SMNA", "SMNAConfig", "VLNBert", "VLNBertConfig",
]
