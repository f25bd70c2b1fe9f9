"""Live agents a replay can run on one episode, each through the one rollout with ``trace.Traced`` / ``PoseRecorder``.

``AGENTS`` (the page's replay sources besides a results file):

- ``checkpoint``: a trained Flax agent (``--checkpoint DIR``, loaded as ``experiments.eval`` does:
  ``train.load_run``, ``train.policy_and_env``, ``train.make_world``), decoded greedily (the policy's argmax, as the
  evaluator's ``greedy``); a robot config (``seq2seq_robot``, ``cma_robot``) runs on the MJX robot;
- ``tier1``: the modular navigator (``vlnjax.agents.modular``), ground-truth detector, pre-explored map;
- ``tier3``: the zero-shot navigator (``vlnjax.agents.zero_shot``) on the symbolic encoder (the ground-truth
  detector tables instead of pixels: its upper bound), the parser as planner, default thresholds;
- ``oracle``: the shortest-path oracle (privileged; a check of the metrics, SR = 1).

``robot=True`` runs a panoramic agent on the MJX robot by waypoints (``RobotEnv(action_space="panoramic")``: each
decision drives to the chosen neighbour; observations rendered at the true pose), as ``experiments.robot_results``.
Programs are compiled once per (agent, robot) and reused for every episode; one lock serialises the JAX work.
"""

from __future__ import annotations

import abc
import dataclasses
import threading
from typing import Any, Optional

import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env import api
from vlnjax.env import rollout as rollout_lib
from vlnjax.env.language import parser as P
from vlnjax.env.robot import env as robot_env
from vlnjax.env.robot import model as robot_model
from vlnjax.viewer import replay as replay_lib
from vlnjax.viewer import trace
from vlnjax.viewer.catalog import RequestError

MAX_SUBGOALS = 12  # as experiments.modular / experiments.tiers
AGENT_KEYS = ("checkpoint", "tier1", "tier3", "oracle")


@dataclasses.dataclass
class Program:
    """A jitted one-episode rollout of one agent in one environment."""

    env: Any
    world: Any
    policy: Any
    params: Any
    fn: Any

    @staticmethod
    def build(env, world, policy, params) -> "Program":
        rec, pol = trace.PoseRecorder(env), trace.Traced(policy)
        cfg = rollout_lib.RolloutConfig(mode="policy", labels=True)

        def run(params, world, episodes, instruction, key):
            ro = rollout_lib.rollout(rec, world, pol, params, episodes, instruction, key, cfg)
            coll = getattr(ro.final, "collisions", None)
            return dict(action=ro.action, live=ro.live, extras=ro.extras, labels=ro.labels, traj=ro.traj,
                        traj_len=ro.traj_len, stopped=ro.final.stopped, collisions=coll)

        return Program(env, world, policy, params, jax.jit(run))

    def __call__(self, episodes, instruction, seed: int = 0) -> dict:
        out = jax.device_get(self.fn(self.params, self.world, episodes, instruction, jax.random.PRNGKey(seed)))
        row0 = lambda x, axis: None if x is None else np.asarray(x).take(0, axis)  # noqa: E731
        return {"action": row0(out["action"], 1), "live": row0(out["live"], 1),
                "extras": {k: row0(v, 1) for k, v in out["extras"].items()},
                "labels": {k: row0(v, 1) for k, v in out["labels"].items()},
                "traj": {k: row0(v, 0) for k, v in out["traj"].items()}, "traj_len": row0(out["traj_len"], 0),
                "stopped": row0(out["stopped"], 0), "collisions": row0(out["collisions"], 0)}


def _one_episode(ds, split: str, row: int):
    arrays = ds.data.arrays(split)
    ep = jax.tree_util.tree_map(lambda x: x[row: row + 1], arrays.episodes)
    return ep, arrays.tokens[row: row + 1]


def robot_waypoints(base_env, base_world, names):
    """A panoramic agent's environment and world on the MJX robot by waypoints (``experiments.robot_results``)."""
    if getattr(base_env, "obs_mode", "features") != "features":
        raise RequestError(409, "this agent reads rendered pixels; on the robot only feature observations are "
                                "available (run it on the graph)")
    if base_env.action_space != "panoramic":
        raise RequestError(409, "only panoramic agents run on the robot by waypoints")
    observe = tuple(f for f in base_env.observe if f in robot_env.OBS_FIELDS)
    env = robot_env.RobotEnv(action_space="panoramic", max_steps=base_env.max_steps, observe=observe,
                             model=robot_model.ModelConfig())
    return env, robot_env.robot_world(base_world, model_cfg=env.model, names=names)


def _subgoal_json(subgoals) -> list[dict]:
    from vlnjax.env import constants as C

    out = []
    for s in subgoals:
        out.append({"text": s.text, "action": s.action, "direction": s.direction,
                    "object": C.OBJECT_CLASSES[s.obj] if s.obj >= 0 else None,
                    "colour": C.COLOURS[s.colour] if s.colour >= 0 else None,
                    "room": C.ROOM_TYPES[s.room] if s.room >= 0 else None})
    return out


def _truncate(subgoals, g: int = MAX_SUBGOALS):
    """The sub-goals as the navigators pack them (``parser.to_slots`` / ``encode_plans``): first g - 1 and the stop."""
    subs = tuple(subgoals)
    return subs if len(subs) <= g else subs[: g - 1] + (subs[-1],)


class Agent(abc.ABC):
    """One replay source: ``replay(ds, split, row, robot)`` -> replay JSON."""

    key = ""
    label = ""
    outputs: list[str] = []
    notes = ""
    dataset: Optional[str] = None  # the dataset it is tied to (a checkpoint's); None: any dataset
    robot_capable = True
    needs_floor_plan = False  # tiers 1 / 3 detect landmarks in rendered views: synthetic houses only

    def __init__(self):
        self._programs: dict = {}
        self._lock = threading.Lock()

    def describe(self) -> dict:
        return {"key": self.key, "label": self.label, "outputs": self.outputs, "notes": self.notes,
                "dataset": self.dataset, "robot": self.robot_capable, "robot_only": getattr(self, "robot_only", False)}

    def check(self, ds, robot: bool) -> None:
        if self.dataset is not None and ds.name != self.dataset:
            raise RequestError(409, f"{self.label} runs on dataset {self.dataset!r}, not {ds.name!r}")
        if robot and not self.robot_capable:
            raise RequestError(409, f"{self.label} does not run on the robot")
        if (self.needs_floor_plan or robot) and ds.data.source != "synthetic":
            raise RequestError(409, f"{self.label} needs floor plans (synthetic houses); {ds.name} has graphs only")

    def program(self, ds, robot: bool) -> Program:
        key = (ds.name, robot)
        if key not in self._programs:
            self._programs[key] = self.build(ds, robot)
        return self._programs[key]

    @abc.abstractmethod
    def build(self, ds, robot: bool) -> Program:
        """The jitted program of this agent for a dataset (and the robot or not)."""

    @abc.abstractmethod
    def instruction(self, ds, split: str, row: int, text: str):
        """This agent's encoding of one instruction (a dataset row, or typed text)."""

    def parse(self, text: str):
        return None

    def replay(self, ds, split: str, row: int, text: str, words: int, robot: bool = False) -> dict:
        self.check(ds, robot)
        with self._lock:
            prog = self.program(ds, robot)
            ep, _ = _one_episode(ds, split, row)
            ro = prog(ep, self.instruction(ds, split, row, text))
        is_robot = isinstance(prog.env, robot_env.RobotEnv)
        label = self.label + (" on the MJX robot" + (" by waypoints" if prog.env.action_space == "panoramic" else "")
                              if is_robot else "")
        return replay_lib.from_rollout(ds, split, row, ro, label=label, source=self.key,
                                       env_kind="robot" if is_robot else "graph", action_space=prog.env.action_space,
                                       words=words, outputs=self.outputs, notes=self.notes, parse=self.parse(text))


class CheckpointAgent(Agent):
    key = "checkpoint"

    def __init__(self, path: str, seed_index: int = 0):
        super().__init__()
        from vlnjax.train import train as train_lib

        cfg, data, fns, agent_cfg, state, meta = train_lib.load_run(path)
        if not 0 <= seed_index < cfg.num_seeds:
            raise ValueError(f"--seed-index {seed_index} out of range: the checkpoint holds {cfg.num_seeds} seed(s) "
                             f"{list(cfg.seeds)}")
        self.cfg, self.data, self.agent_cfg = cfg, data, agent_cfg
        self.params = jax.tree_util.tree_map(lambda x: x[seed_index], state.params)
        self.policy, self.env = train_lib.policy_and_env(cfg, fns, agent_cfg)
        self._train = train_lib
        self.dataset = data.name
        self.robot_only = cfg.env == "robot"
        self.robot_capable = cfg.env == "robot" or (agent_cfg.action_space == "panoramic" and
                                                    agent_cfg.obs_mode == "features")
        it = meta.get("iteration")
        self.label = f"{cfg.name} ({cfg.model}) from {path}, iteration {it}, seed {cfg.seeds[seed_index]}"
        has = ["action probabilities", "textual attention"]
        missing = []
        m = agent_cfg
        if getattr(m, "progress_monitor", False):
            has.append("progress monitor")
        else:
            missing.append("progress monitor")
        if getattr(m, "room_head", None):
            has.append("room prediction")
        else:
            missing.append("room head")
        self.outputs = has
        self.notes = (f"{cfg.model} has no {' or '.join(missing)}." if missing else "") + \
            " Greedy decoding (argmax of the policy), as the evaluator's 'greedy'."

    def build(self, ds, robot: bool) -> Program:
        world = self._train.make_world(self.cfg, self.data, self.agent_cfg)
        env = self.env
        if robot and not isinstance(env, robot_env.RobotEnv):
            env, world = robot_waypoints(env, world, list(self.data.scans.scans))
        return Program.build(env, world, self.policy, self.params)

    def replay(self, ds, split, row, text, words, robot=False):
        return super().replay(ds, split, row, text, words, robot or self.robot_only)

    def instruction(self, ds, split, row, text):
        from vlnjax.train import data as data_lib

        tok = np.asarray(ds.data.split(split).tokens[row: row + 1])
        tok = data_lib.blank_tokens(tok) if self.cfg.blank_language else tok
        return api.Instruction(tokens=jnp.asarray(tok, jnp.int32))


class OracleAgent(Agent):
    key = "oracle"
    label = "shortest-path oracle (privileged)"
    outputs: list[str] = []
    notes = "The oracle follows the teacher's next hop: it has no outputs to show (a check of the metrics, SR = 1)."

    def build(self, ds, robot):
        from vlnjax.agents import baselines
        from vlnjax.agents.modular import policy as mp

        env, world = baselines.PANORAMIC, mp.world_of(ds.data.houses)
        if robot:
            env, world = robot_waypoints(env, world, list(ds.data.scans.scans))
        return Program.build(env, world, baselines.ShortestPathOracle(), None)

    def instruction(self, ds, split, row, text):
        return api.Instruction(tokens=jnp.zeros((1, 1), jnp.int32))


class Tier1Agent(Agent):
    key = "tier1"
    needs_floor_plan = True
    label = "tier 1: modular navigator (ground-truth detector, pre-explored map)"
    outputs = ["parse and sub-goal", "candidate scores", "visited set"]
    notes = "Tier 1 scores candidates (not probabilities); it has no attention, progress monitor or room head."

    def build(self, ds, robot):
        from vlnjax.agents.modular import detectors as det
        from vlnjax.agents.modular import planner as pl
        from vlnjax.agents.modular import policy as mp

        tables = det.build_tables(ds.data.houses, name=ds.name, progress=False)
        params = mp.make_params(ds.data.houses, tables["ground_truth"])
        env, world = mp.ENV, mp.world_of(ds.data.houses)
        if robot:
            env, world = robot_waypoints(env, world, list(ds.data.scans.scans))
        return Program.build(env, world, mp.ModularPolicy(pl.PlannerConfig(knowledge="map")), params)

    def instruction(self, ds, split, row, text):
        from vlnjax.agents.modular import policy as mp

        house = [int(ds.data.split(split).episodes.house[row])]
        return mp.instruction_of([text], house, MAX_SUBGOALS)[0]

    def parse(self, text):
        return _subgoal_json(_truncate(P.parse(text).subgoals))


class Tier3Agent(Agent):
    key = "tier3"
    needs_floor_plan = True
    label = "tier 3: zero-shot navigator (symbolic encoder: ground-truth detector tables, upper bound)"
    outputs = ["plan and sub-goal", "candidate scores", "memory graph (visited, frontier, backtrack target)"]
    notes = ("Tier 3 scores candidates by view-text similarity (not probabilities); parser planner, default "
             "thresholds (stop 0.5, advance 0.5).")

    def __init__(self):
        super().__init__()
        self._keys: dict = {}

    def _phrase_keys(self, ds):
        from vlnjax.agents.zero_shot import planner as zp
        from vlnjax.agents.zero_shot import policy as zpol

        if ds.name not in self._keys:
            texts = [t for s in ds.texts.values() for t in s]
            self._keys[ds.name] = zpol.phrase_keys(zp.plan_all(zp.ParserPlanner(), texts))
        return self._keys[ds.name]

    def build(self, ds, robot):
        from vlnjax.agents.modular import detectors as det
        from vlnjax.agents.zero_shot import policy as zpol

        tables = det.build_tables(ds.data.houses, name=ds.name, progress=False)
        keys = self._phrase_keys(ds)
        views = zpol.symbolic_views(tables["ground_truth"]).astype(np.float16)
        params = zpol.make_params(ds.data.houses, views, zpol.symbolic_table(keys))
        env, world = zpol.ENV, zpol.world_of(ds.data.houses)
        if robot:
            env, world = robot_waypoints(env, world, list(ds.data.scans.scans))
        return Program.build(env, world, zpol.ZeroShotPolicy(), params)

    def instruction(self, ds, split, row, text):
        from vlnjax.agents.zero_shot import planner as zp
        from vlnjax.agents.zero_shot import policy as zpol

        house = [int(ds.data.split(split).episodes.house[row])]
        return zpol.instruction_of([zp.ParserPlanner().plan(text)], self._phrase_keys(ds), house, MAX_SUBGOALS)

    def parse(self, text):
        from vlnjax.agents.zero_shot import planner as zp
        from vlnjax.agents.zero_shot import policy as zpol

        return _subgoal_json(_truncate(zpol.final_clause(zp.ParserPlanner().plan(text))))
