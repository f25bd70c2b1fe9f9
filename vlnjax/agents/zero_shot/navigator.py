"""Tier 3, the zero-shot navigator's scoring functions: view-text similarity + graph memory, one episode (vmap batches).

No VLN training. What it is given (``Scene``, gathered per episode from the policy's params):

- ``emb [V, 36, D]``: an L2-normalised embedding of each of the 36 views of every viewpoint of its house (a CLIP-style
  image encoder's output, precomputed so that navigation is table lookups). The navigator reads the rows of the
  viewpoint it stands on and, for the **one-hop lookahead**, of the neighbours it could step to (a peek one edge ahead,
  like R2R agents that look ahead in the simulator; the peek moves nothing and is not charged to the trajectory);
- the viewpoint graph only as the agent observes it: the neighbour rows ``nbr / nbr_mask / edge_len [V, K]`` are read
  at visited viewpoints only (the candidates shown there), so the known graph is the visited nodes and their edges.

and the instruction as ordered sub-goals (``Goals``: from a ``Planner``; each located sub-goal has a text embedding
``query [G, D]`` of its landmark / room, the others are free moves or turns with a direction cue).

Per step at viewpoint v (``advance`` then ``decide``):

1. sims ``s_g = max_views <q_g, emb[v, view]>`` (rows ``here_rows`` of the panorama). The sub-goal pointer advances
   past a located sub-goal when ``s_g >= advance_threshold`` (or when the next one already matches: a landmark missed
   on the way), past a free one at once; a done sub-goal's direction ("turn left") is armed for the next move, and
   while a cue is armed nothing later is done (it waits for the move). The last sub-goal is the stop clause.
2. **goal verification**: with the pointer on the stop clause (and no cue waiting), STOP when its similarity here
   passes ``stop_threshold`` (a bare "stop" without target stops at once); ``verify=False`` (ablation) stops as soon
   as the pointer gets there. STOP also at the step budget, or when the known graph has no frontier left.
3. candidate score ``c_k = <q_g, emb[v, view_k]> + lookahead * max_views <q_g, emb[nbr_k, view]> + direction_bonus
   * [nbr_k in the cued half-plane]`` (``planner.direction_match`` of tier 1: relative heading > 0 is right).
4. **graph memory** (``memory=True``): every unvisited candidate joins the frontier with its latest score; **cycle
   detection**: a visited node is never an exploration target; the target is the frontier node of best ``score -
   travel_cost * metres`` over the known graph (an adjacent candidate or, after a dead end or when a remembered
   frontier is better, a far one: **backtracking**, kept until reached), and the agent walks the shortest path of
   the known graph to it. ``memory=False`` (ablation): greedy argmax of the candidate scores, revisits allowed.
"""

from __future__ import annotations

import dataclasses

import flax.struct as struct
import jax
import jax.numpy as jnp

from vlnjax.agents.modular.planner import direction_match
from vlnjax.env import constants as C

NEG = -1e9


@dataclasses.dataclass(frozen=True)
class NavigatorConfig:
    memory: bool = True  # graph memory (frontier, never revisit to explore, backtracking); False: greedy
    lookahead: float = 0.5  # weight of the one-hop lookahead similarity (0: off)
    verify: bool = True  # goal verification by the stop clause's similarity (False: stop when the pointer gets there)
    stop_threshold: float = 0.5  # cosine similarity of the stop clause at which to stop (tune on val_seen only)
    advance_threshold: float = 0.5  # cosine similarity at which a located sub-goal counts as reached
    direction_bonus: float = 0.1  # score added to candidates in the cued half-plane
    travel_cost: float = 0.0  # score per metre of walking (known graph) to a frontier (0: best val_seen SR)
    future_weight: float = 0.8  # later sub-goals' similarity counts in a candidate's score, weighted w ** (g' - g)
    step_budget: int = 15  # STOP at this many actions (<= the environment's max_steps to matter)
    here_rows: tuple[int, ...] = (0, 1, 2)  # panorama rows (elevation -30, 0, +30 deg) read for "is it here"

    def __post_init__(self):
        if self.step_budget < 1:
            raise ValueError(f"NavigatorConfig.step_budget must be >= 1, got {self.step_budget}")
        bad = [r for r in self.here_rows if not 0 <= r < C.NUM_ELEVATIONS]
        if not self.here_rows or bad:
            raise ValueError(f"NavigatorConfig.here_rows must be a non-empty subset of 0..{C.NUM_ELEVATIONS - 1}, "
                             f"got {self.here_rows}")
        if self.lookahead < 0 or self.travel_cost < 0 or not 0 <= self.future_weight <= 1:
            raise ValueError(f"NavigatorConfig: lookahead / travel_cost must be >= 0 and future_weight in [0, 1], got "
                             f"{self.lookahead} / {self.travel_cost} / {self.future_weight}")


@struct.dataclass
class Goals:
    """One episode's sub-goals (vmapped: leading B). G = max sub-goals; the last real one is the stop clause."""

    query: jax.Array  # [G, D] L2-normalised text embedding of each sub-goal's target (zeros where none)
    located: jax.Array  # [G] bool the sub-goal has a target to match (landmark and / or room)
    direction: jax.Array  # [G] int32 index into parser.DIRECTIONS (0: none)
    mask: jax.Array  # [G] bool real sub-goals
    num: jax.Array  # [] int32 number of real sub-goals (>= 1)


@struct.dataclass
class Scene:
    """What the navigator reads of its house (one episode)."""

    emb: jax.Array  # [V, 36, D] view embeddings (any float dtype)
    nbr: jax.Array  # [V, K] int32 neighbour viewpoints (read at visited rows only)
    nbr_mask: jax.Array  # [V, K] bool
    edge_len: jax.Array  # [V, K] float32 metres


@struct.dataclass
class Memory:
    subgoal: jax.Array  # [] int32 pointer (num - 1: on the stop clause)
    direction: jax.Array  # [] int32 armed direction cue (0 none)
    visited: jax.Array  # [V] bool
    frontier: jax.Array  # [V] bool seen as a candidate of a visited node, not visited
    fscore: jax.Array  # [V] float32 latest candidate score of each frontier node
    target: jax.Array  # [] int32 frontier node being backtracked to (-1: none)
    path: jax.Array  # [T + 1] int32 viewpoints stood on, in order (-1 padded)
    path_len: jax.Array  # [] int32
    last_node: jax.Array  # [] int32 viewpoint of the previous decision (-1 before the first)


def init_memory(num_viewpoints: int, max_steps: int) -> Memory:
    v = num_viewpoints
    return Memory(subgoal=jnp.zeros((), jnp.int32), direction=jnp.zeros((), jnp.int32),
                  visited=jnp.zeros((v,), bool), frontier=jnp.zeros((v,), bool),
                  fscore=jnp.full((v,), NEG, jnp.float32), target=jnp.full((), -1, jnp.int32),
                  path=jnp.full((max_steps + 1,), -1, jnp.int32), path_len=jnp.zeros((), jnp.int32),
                  last_node=jnp.full((), -1, jnp.int32))


def view_sims(emb_views, query):
    """[..., 36, D] x [G, D] -> [..., G, 36] cosine similarities (float32)."""
    return jnp.einsum("...vd,gd->...gv", emb_views.astype(jnp.float32), query.astype(jnp.float32))


def here_sims(scene: Scene, node, goals: Goals, cfg: NavigatorConfig):
    """[G] best similarity of each sub-goal over the views of ``node`` in rows ``cfg.here_rows``."""
    s = view_sims(scene.emb[node], goals.query)  # [G, 36]
    rows = jnp.asarray([r * C.NUM_HEADINGS + h for r in cfg.here_rows for h in range(C.NUM_HEADINGS)])
    return jnp.max(s[:, rows], -1)


def known_dist(scene: Scene, visited, source, iters: int):
    """[V] metres from ``source`` over the known graph: paths whose interior nodes are visited, along edges seen at a
    visited end (Bellman-Ford, ``iters`` relaxations >= the number of visited nodes + 1 makes it exact)."""
    v = visited.shape[0]
    d = jnp.full((v,), jnp.inf).at[source].set(0.0)
    pushers = visited | (jnp.arange(v) == source)
    edge_ok = scene.nbr_mask & (visited[:, None] | visited[scene.nbr])  # edge seen from a visited end

    def relax(_, d):
        contrib = jnp.where(pushers[:, None] & edge_ok, d[:, None] + scene.edge_len, jnp.inf)
        return d.at[scene.nbr].min(contrib)

    return jax.lax.fori_loop(0, iters, relax, d)


def advance(goals: Goals, mem: Memory, here, sims, cfg: NavigatorConfig) -> Memory:
    """Mark ``here`` visited (path, frontier) and move the pointer past every sub-goal done at it (module doc,
    step 1). ``sims`` [G]: ``here_sims`` at ``here``."""
    moved = (mem.last_node >= 0) & (mem.last_node != here)
    grow = moved | (mem.last_node < 0)
    slot = jnp.minimum(mem.path_len, mem.path.shape[0] - 1)
    mem = mem.replace(visited=mem.visited.at[here].set(True), frontier=mem.frontier.at[here].set(False),
                      direction=jnp.where(moved, 0, mem.direction),
                      path=jnp.where(grow, mem.path.at[slot].set(here), mem.path),
                      path_len=mem.path_len + grow.astype(jnp.int32),
                      target=jnp.where(mem.target == here, -1, mem.target))
    g_max = goals.located.shape[0]
    last = goals.num - 1  # the stop clause: verified in ``decide``, never advanced past
    reached = goals.located & (sims >= cfg.advance_threshold)  # [G]

    def body(_, m):
        g = m.subgoal
        gi = jnp.minimum(g, g_max - 1)
        gn = jnp.minimum(g + 1, g_max - 1)
        skip = (g + 1 < last) & reached[gn]  # the next landmark is here already: this one was missed on the way
        done = (g < last) & (~goals.located[gi] | reached[gi] | skip) & (m.direction == 0)
        d = goals.direction[gi]
        return m.replace(subgoal=jnp.where(done, g + 1, g), direction=jnp.where(done & (d > 0), d, m.direction))

    return jax.lax.fori_loop(0, g_max, body, mem)


def candidate_scores(scene: Scene, goals: Goals, mem: Memory, here, heading, cand_node, cand_mask, cand_view,
                     cfg: NavigatorConfig):
    """[K] score of each candidate (module doc, step 3; masked slots NEG). ``heading`` [K]: the relative heading of
    each (radians, > 0 is right). With ``cfg.future_weight`` w > 0 the later located sub-goals count too, sub-goal
    g + j weighted w ** j (max over them): a later landmark seen in a direction is on the way."""
    g_max = goals.located.shape[0]
    gi = jnp.minimum(mem.subgoal, g_max - 1)
    j = jnp.arange(g_max)
    weight = jnp.where(j == gi, 1.0, jnp.where((j > gi) & (j < goals.num) & goals.located,
                                               cfg.future_weight ** jnp.maximum(j - gi, 0).astype(jnp.float32), 0.0))
    if cfg.future_weight == 0:
        weight = (j == gi).astype(jnp.float32)
    toward = view_sims(scene.emb[here][cand_view][:, None], goals.query)[:, :, 0]  # [K, G] the candidate's view
    s = toward
    if cfg.lookahead > 0:
        ahead = jnp.max(view_sims(scene.emb[cand_node], goals.query), -1)  # [K, G] best view seen from the candidate
        s = s + cfg.lookahead * ahead
    s = jnp.max(jnp.where(weight[None] > 0, weight[None] * s, NEG), -1)
    cue = jnp.where(mem.direction > 0, mem.direction, goals.direction[gi])
    return jnp.where(cand_mask, s + cfg.direction_bonus * direction_match(cue, heading), NEG)


def decide(scene: Scene, goals: Goals, mem: Memory, here, sims, t, rel_heading, cand_node, cand_mask, cand_view,
           cfg: NavigatorConfig):
    """One decision after ``advance`` (``sims`` [G] its ``here_sims``; ``t`` actions so far): (action [] int32 =
    candidate slot or K for STOP, memory, scores [K + 1], backtrack [] bool: the move goes back onto a visited
    viewpoint)."""
    k = cand_node.shape[0]
    last = goals.num - 1
    on_stop = (mem.subgoal >= last) & (mem.direction == 0)
    stop_ok = ~goals.located[jnp.maximum(last, 0)] | (sims[jnp.maximum(last, 0)] >= cfg.stop_threshold)
    stop = on_stop & (stop_ok if cfg.verify else True)
    stop = stop | (t >= cfg.step_budget) | ~cand_mask.any()
    c = candidate_scores(scene, goals, mem, here, rel_heading, cand_node, cand_mask, cand_view, cfg)
    if not cfg.memory:
        a = jnp.argmax(c).astype(jnp.int32)
        return jnp.where(stop, k, a).astype(jnp.int32), mem, jnp.concatenate([c, jnp.where(stop, 1.0, NEG)[None]]), \
            jnp.zeros((), bool)
    unvisited = cand_mask & ~mem.visited[cand_node]
    frontier = mem.frontier.at[cand_node].max(unvisited)
    fscore = mem.fscore.at[jnp.where(unvisited, cand_node, scene.nbr.shape[0])].set(c, mode="drop")
    iters = mem.path.shape[0] + 1
    d_here = known_dist(scene, mem.visited, here, iters)
    util = jnp.where(frontier, fscore - cfg.travel_cost * d_here, -jnp.inf)
    fresh = jnp.argmax(util).astype(jnp.int32)
    keep = (mem.target >= 0) & frontier[jnp.maximum(mem.target, 0)]
    target = jnp.where(keep, mem.target, fresh)
    stop = stop | ~frontier.any()  # explored every node it knows of
    d_tgt = known_dist(scene, mem.visited, target, iters)
    usable = cand_mask & (mem.visited[cand_node] | (cand_node == target))
    via = jnp.where(usable, d_tgt[cand_node] + scene.edge_len[here], jnp.inf)
    a = jnp.argmin(via).astype(jnp.int32)
    adjacent = (cand_node == target) & cand_mask
    a = jnp.where(adjacent.any(), jnp.argmax(adjacent), a).astype(jnp.int32)
    backtrack = ~stop & ~adjacent.any()
    mem = mem.replace(frontier=frontier, fscore=fscore, target=jnp.where(backtrack, target, -1))
    scores = jnp.concatenate([jnp.where(unvisited, c, NEG), jnp.where(stop, 1.0, NEG)[None]])
    return jnp.where(stop, k, a).astype(jnp.int32), mem, scores, backtrack
