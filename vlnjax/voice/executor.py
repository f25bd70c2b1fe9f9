"""Execute a plan: each sub-task on the graph environment or on the MJX robot by waypoints, with the safety monitor,
a command queue checked between steps, and one feedback line per event.

    ex = Executor(agent, houses, feedback=print)              # graph; robot=RobotDriver(...) for the MJX robot
    result = ex.run(plan, house=0, node=5, heading=0.0, queue=CommandQueue(front_end))

Per sub-task the agent's policy is started on the sub-task's instruction at the current pose (``policy.init``) and
stepped decision by decision -- the body of the one rollout (``vlnjax.env.rollout``: ``act``, ``env.step``,
``commit``), one jitted call per decision, so the host can look at the queue and the monitor between steps (a test
checks the trajectory equals ``rollout.rollout``'s). On the robot a decision's neighbour is driven to with
``RobotDriver.drive`` (monitored control ticks) and the robot's pose carries over between sub-tasks.

Events (``Event.kind``): ``plan``, ``start`` ("heading to the kitchen"), ``arrived`` (the agent stopped; with the
ground-truth check ``reached``), ``gave_up`` (step / time budget), ``blocked`` / ``collision`` (the monitor halted the
robot: the plan is aborted), ``cancelled`` (a stop command arrived: the plan is aborted), ``queued`` (another command
arrived: it waits until this plan is done), ``done``.
"""

from __future__ import annotations

import dataclasses
import queue as queue_lib
import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.world import types
from vlnjax.voice import intent as I
from vlnjax.voice import monitor as Mon

OBJECT_NEAR = 2.0  # metres: a viewpoint this close (planar) to an object "is at" it (the goal check)


@dataclasses.dataclass
class Event:
    kind: str
    text: str
    subtask: int = -1
    data: dict = dataclasses.field(default_factory=dict)

    def line(self) -> str:
        return f"[{self.kind}] {self.text}"


class CommandQueue:
    """Commands arriving while a plan runs: text, or (audio, sample_rate) for the front end to transcribe. The
    executor polls it between steps (``poll``: non-blocking, the command's ``Plan`` or None)."""

    def __init__(self, front_end=None):
        self.front_end = front_end
        self._q = queue_lib.Queue()
        self.later: list[I.Plan] = []  # non-stop commands received mid-plan, to run after it

    def put(self, command) -> None:
        self._q.put(command)

    def poll(self) -> I.Plan | None:
        try:
            cmd = self._q.get_nowait()
        except queue_lib.Empty:
            return None
        if isinstance(cmd, I.Plan):
            return cmd
        if isinstance(cmd, str):
            return self.front_end.read(cmd).plan if self.front_end is not None else I.plan_command(cmd)
        audio, rate = cmd
        return self.front_end.hear(audio, rate).plan


@dataclasses.dataclass
class SubTaskResult:
    subtask: I.SubTask
    outcome: str  # arrived | gave_up | blocked | collision | cancelled
    nodes: list  # viewpoints visited (start first)
    poses: list  # robot: (x, y, heading) after every control tick; graph: viewpoint positions
    steps: int
    seconds: float
    reached: bool | None  # ground truth: the goal's room / object is where it stopped (None for follow)


@dataclasses.dataclass
class ExecutionResult:
    plan: I.Plan
    subtasks: list
    events: list
    aborted: str  # "" or why the plan ended early
    seconds: float

    @property
    def nodes(self) -> list:
        out = []
        for r in self.subtasks:
            out.extend(r.nodes if not out else r.nodes[1:])
        return out

    def to_json(self) -> dict:
        return {"plan": self.plan.to_json(), "aborted": self.aborted, "seconds": self.seconds,
                "events": [dataclasses.asdict(e) for e in self.events],
                "subtasks": [{"outcome": r.outcome, "nodes": [int(n) for n in r.nodes],
                              "poses": [[float(v) for v in p] for p in r.poses], "steps": r.steps,
                              "seconds": r.seconds, "reached": r.reached, "subtask": r.subtask.to_json()}
                             for r in self.subtasks]}


def reached(houses, h: int, node: int, target: I.Target) -> bool:
    """Ground truth: viewpoint ``node`` of house ``h`` is in a room of the target's type and (for an object) within
    ``OBJECT_NEAR`` m of an object of its class / colour (in that room when one is named)."""
    room = int(houses.vp_room[h, node])
    rtype = int(houses.room_type[h, room]) if room >= 0 else -1
    if target.obj < 0 and target.colour < 0:
        return target.room >= 0 and rtype == target.room
    m = np.asarray(houses.obj_mask[h]).copy()
    if target.obj >= 0:
        m &= np.asarray(houses.obj_class[h]) == target.obj
    if target.colour >= 0:
        m &= np.asarray(houses.obj_colour[h]) == target.colour
    if target.room >= 0:
        m &= np.asarray(houses.room_type[h])[np.asarray(houses.obj_room[h])] == target.room
    d = np.linalg.norm(np.asarray(houses.obj_pos[h]) - np.asarray(houses.vp_pos[h, node, :2]), axis=-1)
    return bool((m & (d < OBJECT_NEAR)).any())


def room_name(houses, h: int, node: int) -> str:
    room = int(houses.vp_room[h, node])
    return C.ROOM_TYPES[int(houses.room_type[h, room])] if room >= 0 else "unknown room"


def one_episode(house: int, node: int, heading: float) -> types.Episodes:
    """A B=1 episode at a pose with no known goal (goal = start: no privileged signal is used)."""
    return types.Episodes(house=jnp.array([house], jnp.int32), start=jnp.array([node], jnp.int32),
                          goal=jnp.array([node], jnp.int32), path=jnp.array([[node, node]], jnp.int32),
                          path_len=jnp.array([1], jnp.int32), heading=jnp.array([heading], jnp.float32),
                          distance=jnp.zeros(1, jnp.float32), path_id=jnp.zeros(1, jnp.int32))


class Executor:
    """Runs plans (see the module doc). ``robot``: a ``voice.robot.RobotDriver`` (None: the graph)."""

    def __init__(self, agent, houses, robot=None, budget: Mon.Budget = Mon.Budget(),
                 feedback: Callable[[Event], None] | None = None, key=None):
        self.agent, self.houses, self.robot, self.budget = agent, houses, robot, budget
        self.feedback = feedback or (lambda e: None)
        self.key = jax.random.PRNGKey(0) if key is None else key
        env, policy = agent.env, agent.policy

        def start(params, world, episodes, instruction, key):
            obs, state = env.reset(world, episodes, jax.random.fold_in(key, 11))
            context, carry = policy.init(params, jax.random.split(key)[0], instruction, obs)
            return obs, state, context, carry

        def decide(params, context, carry, obs, key):
            action, carry, _ = policy.act(params, context, carry, obs, key)
            return action, carry

        def step(params, world, context, carry, obs, state, action, key):
            new_obs, new_state, _, _, _ = env.step(world, state, action, key)
            return new_obs, new_state, policy.commit(params, context, carry, obs, action)

        def init_only(params, instruction, obs, key):
            return policy.init(params, jax.random.split(key)[0], instruction, obs)

        self._start, self._decide, self._step = jax.jit(start), jax.jit(decide), jax.jit(step)
        self._init = jax.jit(init_only)
        self._commit = jax.jit(lambda params, context, carry, obs, action: policy.commit(params, context, carry, obs,
                                                                                         action))

    def _emit(self, events, kind, text, i=-1, **data):
        e = Event(kind, text, i, data)
        events.append(e)
        self.feedback(e)

    def _check_queue(self, q, events, i) -> bool:
        """True when a stop command arrived (the plan is to be cancelled)."""
        while q is not None:
            p = q.poll()
            if p is None:
                return False
            if p.intent == "stop":
                self._emit(events, "cancelled", f"stop received (\"{p.transcript}\"): plan cancelled", i)
                return True
            if p.ok:
                q.later.append(p)
                self._emit(events, "queued", f"queued for after this plan: {p.message}", i)
            else:
                self._emit(events, "queued", f"ignored while busy: {p.message}", i)
        return False

    def run(self, plan: I.Plan, house: int, node: int, heading: float = 0.0, queue: CommandQueue | None = None,
            robot_state=None) -> ExecutionResult:
        t0 = time.perf_counter()
        events: list[Event] = []
        results: list[SubTaskResult] = []
        self._emit(events, "plan", plan.message)
        aborted = ""
        if not plan.ok:
            return ExecutionResult(plan, results, events, "refused" if plan.refused else "nothing to do",
                                   time.perf_counter() - t0)
        if self.robot is not None and robot_state is None:
            robot_state = self.robot.reset(one_episode(house, node, heading))
        for i, st in enumerate(plan.subtasks):
            if self._check_queue(queue, events, i):
                aborted = "cancelled"
                break
            what = st.describe()
            self._emit(events, "start", f"heading to {st.target.words()}" if st.kind != "follow" else
                       f"following: {st.instruction}", i)
            if self.robot is None:
                res, node, heading = self._graph_subtask(i, st, house, node, heading, queue, events)
            else:
                res, robot_state = self._robot_subtask(i, st, house, robot_state, queue, events)
                node = res.nodes[-1]
            results.append(res)
            if res.outcome in ("cancelled", "blocked", "collision"):
                aborted = res.outcome
                break
            if res.outcome == "arrived":
                check = "" if res.reached is None else (" (checked: it is there)" if res.reached else
                                                        f" (checked: not there; this is the {room_name(self.houses, house, node)})")
                self._emit(events, "arrived", f"arrived: {what} done after {res.steps} steps{check}", i,
                           reached=res.reached)
            else:
                self._emit(events, "gave_up", f"gave up on \"{what}\" after {res.steps} steps (budget)", i)
        self._emit(events, "done", "plan aborted: " + aborted if aborted else "plan done")
        self.robot_state = robot_state
        return ExecutionResult(plan, results, events, aborted, time.perf_counter() - t0)

    def _graph_subtask(self, i, st, house, node, heading, queue, events):
        t0 = time.perf_counter()
        agent = self.agent
        instr = agent.instruction([st], [house])
        key = jax.random.fold_in(self.key, i)
        obs, state, context, carry = self._start(agent.params, agent.world, one_episode(house, node, heading), instr,
                                                 key)
        nodes, outcome, steps = [int(node)], "gave_up", 0
        k_max = int(obs.action_mask.shape[-1]) - 1
        for t in range(min(self.budget.steps, agent.env.max_steps)):
            if self._check_queue(queue, events, i):
                outcome = "cancelled"
                break
            if time.perf_counter() - t0 > self.budget.seconds:
                break
            k = jax.random.fold_in(key, t + 1)
            action, carry2 = self._decide(agent.params, context, carry, obs, jax.random.split(k)[0])
            if int(action[0]) >= k_max:
                outcome = "arrived"
                break
            obs, state, carry = self._step(agent.params, agent.world, context, carry2, obs, state, action,
                                           jax.random.fold_in(k, 7))
            steps += 1
            nodes.append(int(state.node[0]))
        node, heading = int(state.node[0]), float(state.heading[0])
        reach = None if st.kind == "follow" else reached(self.houses, house, node, st.target)
        pos = [tuple(float(v) for v in np.asarray(self.houses.vp_pos[house, n, :2])) for n in nodes]
        return SubTaskResult(st, outcome, nodes, pos, steps, time.perf_counter() - t0, reach), node, heading

    def _robot_subtask(self, i, st, house, rstate, queue, events):
        t0 = time.perf_counter()
        agent, drv = self.agent, self.robot
        instr = agent.instruction([st], [house])
        key = jax.random.fold_in(self.key, i)
        obs = drv.observe(rstate)
        context, carry = self._init(agent.params, instr, obs, key)
        nodes, poses, outcome, steps, sim_s = [int(rstate.node[0])], [drv.pose(rstate)], "gave_up", 0, 0.0
        k_max = int(obs.action_mask.shape[-1]) - 1
        for t in range(self.budget.steps):
            if self._check_queue(queue, events, i):
                outcome = "cancelled"
                break
            if sim_s > self.budget.seconds:
                break
            k = jax.random.fold_in(key, t + 1)
            action, carry2 = self._decide(agent.params, context, carry, obs, jax.random.split(k)[0])
            a = int(action[0])
            if a >= k_max:
                outcome = "arrived"
                break
            nb = int(self.houses.nbr[house, int(rstate.node[0]), a])
            rstate, rep = drv.drive(rstate, np.asarray(self.houses.vp_pos[house, nb, :2]))
            sim_s += rep.ticks * drv.tick_s
            steps += 1
            poses.extend(rep.poses)
            carry = self._commit(agent.params, context, carry2, obs, action)
            obs = drv.observe(rstate)
            nodes.append(int(rstate.node[0]))
            if rep.outcome in ("blocked", "collision"):
                outcome = rep.outcome
                msg = Mon.blocked_message(rep.clearance, rep.surface) if rep.outcome == "blocked" else \
                    f"collision: stopped touching {'a wall' if rep.surface == 'wall' else 'an obstacle'}"
                self._emit(events, rep.outcome, msg, i, clearance=rep.clearance, surface=rep.surface)
                break
        node = int(rstate.node[0])
        reach = None if st.kind == "follow" else reached(self.houses, house, node, st.target)
        return SubTaskResult(st, outcome, nodes, poses, steps, time.perf_counter() - t0, reach), rstate
