"""What a training run is built from, shared by ``train`` and ``pretrain_vln`` (which ``train`` imports for
``init_from``): the config checks that need the code, the agent and environment of a config, its data.

    cfg = check_config(configs.get_config("smna"))
    data = build_data(cfg)                        # NavData (synthetic dataset, or real R2R files)
    fns, agent_cfg = make_agent(cfg, data)        # AgentFns, AgentConfig (vocabulary and length from the data)
    env = make_env(cfg, agent_cfg)                # GraphNavEnv or the MJX RobotEnv
"""

from __future__ import annotations

from vlnjax.env import r2r
from vlnjax.env.graph_nav import GraphNavEnv, RewardConfig
from vlnjax.env.perception.render import RenderConfig
from vlnjax.env.world import dataset as dataset_lib
from vlnjax.models import base as mbase
from vlnjax.models import registry
from vlnjax.train import configs as configs_lib
from vlnjax.train import data as data_lib
from vlnjax.train import decode as decode_lib


class NonFiniteError(FloatingPointError):
    """A loss term, the gradient or the update became NaN/Inf; the message names the iteration and the term."""


def check_config(cfg: configs_lib.TrainConfig) -> configs_lib.TrainConfig:
    """What ``configs`` (a leaf module) cannot check without the code it configures: the synthetic dataset's and
    the decoder's names, the real-R2R task files' splits. Returns ``cfg``; raises ConfigError naming the field and
    the value."""
    if not cfg.real_r2r and cfg.dataset not in dataset_lib.CONFIGS:
        raise configs_lib.ConfigError(
            f"TrainConfig.dataset={cfg.dataset!r} is not a synthetic dataset config {sorted(dataset_lib.CONFIGS)}"
            f"{configs_lib._suggest(cfg.dataset, dataset_lib.CONFIGS)}")
    if not cfg.real_r2r and cfg.speaker_noise > 0:
        version = cfg.speaker or dataset_lib.CONFIGS[cfg.dataset].speaker.version
        if version != "v2":
            raise configs_lib.ConfigError(
                f"TrainConfig.speaker_noise={cfg.speaker_noise} needs the v2 speaker; dataset {cfg.dataset!r} with "
                f"speaker={cfg.speaker or '(its default)'!r} speaks {version} (add speaker=v2)")
    if cfg.decode not in decode_lib.DECODERS:
        raise configs_lib.ConfigError(
            f"TrainConfig.decode={cfg.decode!r} is not one of {list(decode_lib.DECODERS)}"
            f"{configs_lib._suggest(cfg.decode, decode_lib.DECODERS)}")
    if cfg.real_r2r:  # the splits the run needs must be among the task files (before any file is read)
        have = [r2r.split_name(f) for f in cfg.r2r_tasks]
        for need in (cfg.train_split, *cfg.eval_splits):
            if need not in have:
                raise configs_lib.ConfigError(
                    f"TrainConfig.r2r_tasks {list(cfg.r2r_tasks)} has no R2R_{need}.json (splits {have}); the run "
                    f"trains on train_split={cfg.train_split!r} and evaluates on eval_splits={list(cfg.eval_splits)}: "
                    f"add the file, or set train_split / eval_splits to splits it has")
    return cfg


def make_agent(cfg: configs_lib.TrainConfig, data: data_lib.NavData):
    """(AgentFns, agent config) of the config's model for the data's vocabulary."""
    agent_cfg = cfg.agent_config(vocab_size=len(data.vocab), max_len=data.max_len)
    model = registry.make_model(cfg.model, agent_cfg)
    return mbase.functional(model), agent_cfg


def make_env(cfg: configs_lib.TrainConfig, agent_cfg):
    """The environment a config trains in (``cfg.env``: the graph, or the MJX robot): the model's action space and
    observation fields, the config's episode length and reward."""
    if cfg.env == "robot":  # imported here: graph-only runs never load MuJoCo MJX
        from vlnjax.env.robot import env as robot_env
        from vlnjax.env.robot import model as robot_model

        return robot_env.RobotEnv(action_space=agent_cfg.action_space, max_steps=cfg.max_steps,
                                  observe=agent_cfg.required_obs(), model=robot_model.ModelConfig(layout=cfg.robot_layout),
                                  success_reward=cfg.success_reward)
    render = RenderConfig(height=cfg.image_size, width=cfg.image_size) if agent_cfg.obs_mode == "pixels" else None
    return GraphNavEnv(action_space=agent_cfg.action_space, max_steps=cfg.max_steps, observe=agent_cfg.required_obs(),
                       obs_mode=agent_cfg.obs_mode, render=render,
                       reward_cfg=RewardConfig(shaping=cfg.reward_shaping, success_reward=cfg.success_reward))


def build_data(cfg: configs_lib.TrainConfig, vocab=None, progress: bool = False) -> data_lib.NavData:
    """The NavData a config names (synthetic dataset, or real R2R files)."""
    check_config(cfg)
    if cfg.real_r2r:
        return data_lib.from_r2r(cfg.r2r_connectivity, cfg.r2r_tasks, cfg.r2r_features or None, vocab=vocab,
                                 features=cfg.features, allow_asymmetric=cfg.r2r_allow_asymmetric)
    extra = {"appearance": cfg.appearance} if cfg.appearance else {}
    ds = data_lib.build_dataset(cfg.dataset, cfg.features, progress=progress, speaker=cfg.speaker,
                                speaker_noise=cfg.speaker_noise, **extra)
    return data_lib.from_synthetic(ds, features=cfg.features)
