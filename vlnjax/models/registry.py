"""``make_model(name, cfg=None, **overrides)``: the model zoo by name.

    name               module    config         fixed
    seq2seq            Seq2Seq   Seq2SeqConfig  action_space="panoramic"
    seq2seq_lowlevel   Seq2Seq   Seq2SeqConfig  action_space="lowlevel"
    follower           Follower  FollowerConfig action_space="panoramic"
    smna               SMNA      SMNAConfig     action_space="panoramic"
    cma                CMA       CMAConfig      action_space="lowlevel" (as VLN-CE)
    cma_panoramic      CMA       CMAConfig      action_space="panoramic"
    vlnbert            VLNBert   VLNBertConfig  action_space="panoramic"
    speaker            NeuralSpeaker  NeuralSpeakerConfig  (not an agent: route -> instruction, neural_speaker.py)

``cfg`` may be the model's config class or a plain ``AgentConfig`` (its fields are copied);
``overrides`` replace config fields. A name's fixed fields must agree with the config.
"""

from __future__ import annotations

from vlnjax.models.base import Agent, AgentConfig
from vlnjax.models.cma import CMA
from vlnjax.models.configs import MODEL_CONFIGS, MODEL_NAMES, model_config  # noqa: F401  (re-exported)
from vlnjax.models.neural_speaker import NeuralSpeaker
from vlnjax.models.seq2seq import Follower, Seq2Seq
from vlnjax.models.smna import SMNA
from vlnjax.models.vlnbert import VLNBert

_MODULES = {"seq2seq": Seq2Seq, "seq2seq_lowlevel": Seq2Seq, "follower": Follower, "smna": SMNA, "cma": CMA,
            "cma_panoramic": CMA, "vlnbert": VLNBert, "speaker": NeuralSpeaker}
# name -> (Flax module, config class, fixed config fields)
MODELS = {name: (_MODULES[name], cfg_cls, fixed) for name, (cfg_cls, fixed) in MODEL_CONFIGS.items()}


def make_model(name: str, cfg: AgentConfig | None = None, **overrides) -> Agent:
    """A Flax agent module by name (see the module docstring); raises ValueError naming bad values."""
    module_cls = MODELS[name][0] if name in MODELS else None
    cfg = model_config(name, cfg, **overrides)
    return module_cls(cfg)
