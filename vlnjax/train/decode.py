"""Decoding strategies for evaluation, by name: ``DECODERS[name](fns, agent_cfg, env_cfg) -> decode``.

``decode(params, tables, episodes [B], tokens [B, L], key) -> (traj [B, T + 1] int32, traj_len [B] int32)`` is a
jittable function of one model's params (the evaluator vmaps it over seeds). Add a strategy with::

    @register("beam")
    def beam(fns, agent_cfg, env_cfg, **options):
        def decode(params, tables, episodes, tokens, key): ...
        return decode

    greedy   the policy's argmax at every step, dropout off (the standard R2R single-run setting)
"""

from __future__ import annotations

from typing import Callable

from vlnjax.train import rollout as rollout_lib

DECODERS: dict[str, Callable] = {}


def register(name: str):
    def deco(make):
        if name in DECODERS:
            raise ValueError(f"decoder {name!r} is already registered")
        DECODERS[name] = make
        return make

    return deco


def make_decoder(name: str, fns, agent_cfg, env_cfg, **options):
    if name not in DECODERS:
        raise ValueError(f"unknown decoder {name!r}; registered: {', '.join(DECODERS)}")
    return DECODERS[name](fns, agent_cfg, env_cfg, **options)


@register("greedy")
def greedy(fns, agent_cfg, env_cfg):
    rcfg = rollout_lib.RolloutConfig(mode="argmax", train=False)

    def decode(params, tables, episodes, tokens, key):
        ro = rollout_lib.rollout(fns, params, tables, episodes, tokens, key, agent_cfg=agent_cfg, env_cfg=env_cfg,
                                 cfg=rcfg)
        return ro.traj, ro.traj_len

    return decode
