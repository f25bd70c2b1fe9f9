"""Modular navigator (tier 1): detectors on a hand-built scene, the planner on a hand-built graph, jit, end to end."""

from __future__ import annotations

import itertools
import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import make_graph_houses

from vlnjax.agents.modular import detectors as Det
from vlnjax.agents.modular import planner as PL
from vlnjax.agents.modular import policy as Pol
from vlnjax.env import constants as C
from vlnjax.env import metrics
from vlnjax.env.language import parser as P
from vlnjax.env.perception import render as R
from vlnjax.env.world import dataset
from vlnjax.env.world import house as house_lib
from vlnjax.env.world.types import to_device
from vlnjax.train import data as data_lib
from vlnjax.train import evaluate as EV

CFG = Det.DetectorConfig()
RED_CHAIR = C.OBJECT_INDEX["chair"] * C.NUM_COLOURS + C.COLOUR_INDEX["red"]


def _scene(occluder: bool):
    """One 8 x 4 m bedroom, a red chair at (5, 2), the camera at (1.5, 2); optionally a wall across at x = 3."""
    box = np.array([[0.0, 0.0, 8.0, 4.0]], np.float32)
    e = house_lib.WALL_HALF
    walls = [[e, e, 8 - e, e], [8 - e, e, 8 - e, 4 - e], [8 - e, 4 - e, e, 4 - e], [e, 4 - e, e, e]]
    # the occluder: a wall across at x = 3; without it the same segment stands outside the room (same shapes: one
    # compile for both cases)
    walls.append([3.0, 0.1, 3.0, 3.9] if occluder else [20.0, 0.1, 20.0, 3.9])
    raw = house_lib.RawHouse(
        room_box=box, room_type=np.array([C.ROOM_INDEX["bedroom"]], np.int32),
        wall_seg=np.array(walls, np.float32), wall_room=np.zeros(len(walls), np.int32),
        door_pos=np.zeros((0, 2), np.float32), door_rooms=np.zeros((0, 2), np.int32),
        obj_pos=np.array([[5.0, 2.0]], np.float32), obj_radius=np.array([0.28], np.float32),
        obj_z=np.array([[0.0, 0.9]], np.float32), obj_class=np.array([C.OBJECT_INDEX["chair"]], np.int32),
        obj_colour=np.array([C.COLOUR_INDEX["red"]], np.int32), obj_room=np.zeros(1, np.int32),
        vp_pos=np.array([[1.5, 2.0, 1.5], [3.5, 2.0, 1.5]], np.float32), vp_room=np.zeros(2, np.int32),
        edges=np.array([[0, 1]], np.int32), edge_len=np.array([2.0], np.float32))
    return house_lib.pad_houses([raw])


@pytest.mark.parametrize("occluder", [False, True])
def test_red_chair_detected_by_ground_truth_and_classical_unless_behind_a_wall(occluder):
    houses = to_device(_scene(occluder))
    gt, cl = Det._detect_chunk(houses, jnp.zeros(2, jnp.int32), jnp.arange(2, dtype=jnp.int32), CFG)
    gt_p, cl_p = np.asarray(gt.present[0, :, RED_CHAIR]), np.asarray(cl.present[0, :, RED_CHAIR])
    facing = C.NUM_HEADINGS * 0 + 3  # heading 90 deg (+x), looking down: the chair 3.5 m ahead
    if occluder:
        assert gt_p.max() == 0.0 and cl_p.max() < 0.05
        return
    assert gt_p[facing] == 1.0 and gt_p[C.NUM_HEADINGS + 3] == 1.0
    assert cl_p.max() >= 0.5 and cl_p[facing] >= 0.5
    by_key = np.asarray(cl.present[0]).max(0).reshape(C.NUM_OBJECT_CLASSES, C.NUM_COLOURS)
    assert np.delete(by_key, C.COLOUR_INDEX["red"], axis=1).max() < 0.05  # only red things are claimed
    assert by_key[C.OBJECT_INDEX["sink"], C.COLOUR_INDEX["red"]] >= 0.5  # same nominal size as a chair
    assert by_key[C.OBJECT_INDEX["fridge"]].max() < 0.05 and by_key[C.OBJECT_INDEX["rug"]].max() < 0.05
    assert np.asarray(gt.present[0, :, :]).sum() == gt_p.sum()  # only the chair is seen
    # at 3.5 m (surface 3.2) it is not "near"; from the viewpoint 1.5 m away (surface 1.2 m) it is
    assert np.asarray(gt.near[0]).max() == 0.0 and np.asarray(gt.near[1, :, RED_CHAIR]).max() > 0.85
    assert np.asarray(cl.near[1, :, RED_CHAIR]).max() > 0.5
    assert int(np.asarray(gt.room[0]).argmax()) == C.ROOM_INDEX["bedroom"]
    assert int(np.asarray(cl.room[0]).argmax()) == C.ROOM_INDEX["bedroom"]


def test_object_palette_is_separable_at_the_colour_tolerance():
    """The classical detector's thresholds are valid for this renderer's flat shading."""
    obj = [np.array(c) * s for c in C.COLOUR_RGB for s in (1.0, R.CAP_SHADE)]
    bg = [np.array(c) * s for c in C.ROOM_RGB for s in (1.0, R.WALL_SHADE_X, R.FLOOR_SHADE, R.CEILING_SHADE)]
    bg += [np.array(R.SKY_RGB), np.array(R.VOID_RGB)]
    assert min(np.abs(o - b).max() for o in obj for b in bg) >= 2 * CFG.colour_tol - 1e-9  # no pixel matches both
    floors = [np.array(c) * R.FLOOR_SHADE for c in C.ROOM_RGB]
    assert min(np.abs(a - b).max() for a, b in itertools.combinations(floors, 2)) > 2 * CFG.floor_tol


# ----------------------------------------------------------------------------- planner on a hand-built graph


def _grid_house():
    """A 4 x 3 grid of viewpoints 2 m apart (node = 4 * row + col), edges between grid neighbours."""
    pos = [(2.0 * c, 2.0 * r, 1.5) for r in range(3) for c in range(4)]
    edges = [(4 * r + c, 4 * r + c + 1) for r in range(3) for c in range(3)]
    edges += [(4 * r + c, 4 * (r + 1) + c) for r in range(2) for c in range(4)]
    return make_graph_houses([(pos, edges)])


def _slots(subgoals, g=4):
    parse = P.Parse(tuple(P.SubGoal(*s, "") for s in subgoals), ())
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x[0]), P.to_slots([parse], g))


def _house_map(houses, near):
    v = houses.vp_mask.shape[1]
    return PL.HouseMap(dist=jnp.asarray(houses.dist[0]), next_hop=jnp.asarray(houses.next_hop[0]),
                       vp_mask=jnp.asarray(houses.vp_mask[0]), near=jnp.asarray(near),
                       room=jnp.full((v, C.NUM_ROOM_TYPES), 1.0 / C.NUM_ROOM_TYPES))


def test_plan_through_two_landmarks_is_the_shortest_path_through_them_in_order():
    houses = _grid_house()
    v = 12
    chair = C.OBJECT_INDEX["chair"] * 8 + C.COLOUR_INDEX["red"]
    sofa = C.OBJECT_INDEX["sofa"] * 8 + C.COLOUR_INDEX["blue"]
    near = np.zeros((v, Det.KEYS), np.float32)
    near[[3, 8], chair] = 1.0  # two red chairs: corner (3) and far left (8)
    near[[11], sofa] = 1.0
    slots = _slots([("pass", "none", C.COLOUR_INDEX["red"], C.OBJECT_INDEX["chair"], -1, 0),
                    ("stop", "none", C.COLOUR_INDEX["blue"], C.OBJECT_INDEX["sofa"], -1, 0)])
    hm = _house_map(houses, near)
    start = 0
    hard = PL.PlannerConfig(miss_cost=100.0)  # skipping a landmark costs more than any detour here
    nodes = np.asarray(PL.plan_path(hm, slots, start, hard, max_len=16))
    path = [int(nodes[0])] + [int(b) for a, b in zip(nodes[:-1], nodes[1:]) if b != a]
    dist = np.asarray(houses.dist[0])
    best = min(dist[start, a] + dist[a, 11] for a in (3, 8))  # brute force over the chairs
    length = sum(dist[a, b] for a, b in zip(path[:-1], path[1:]))
    assert path[-1] == 11 and (3 in path or 8 in path)
    assert math.isclose(length, best, rel_tol=1e-5) and math.isclose(best, 10.0)
    # order matters: the sofa first, then a chair, ends at a chair
    slots2 = _slots([("pass", "none", C.COLOUR_INDEX["blue"], C.OBJECT_INDEX["sofa"], -1, 0),
                     ("stop", "none", C.COLOUR_INDEX["red"], C.OBJECT_INDEX["chair"], -1, 0)])
    nodes = [int(x) for x in np.asarray(PL.plan_path(hm, slots2, start, hard, max_len=16))]
    assert 11 in nodes and nodes[-1] in (3, 8) and nodes.index(11) < len(nodes) - 1
    assert math.isclose(sum(dist[a, b] for a, b in zip(nodes[:-1], nodes[1:])), dist[0, 11] + dist[11, 3])
    # a soft cost of 5 m: the sofa detour (14 m in all) costs more than skipping it (4 m + 5 m), so it is skipped
    soft = [int(x) for x in np.asarray(PL.plan_path(hm, slots2, start, PL.PlannerConfig(miss_cost=5.0), max_len=16))]
    assert 11 not in soft and soft[-1] == 8


def test_direction_cue_and_stop_scores():
    houses = _grid_house()
    hm = _house_map(houses, np.zeros((12, Det.KEYS), np.float32))
    # "turn left" with nothing located: at node 5 facing +x (heading 90 deg), left is -y? R2R heading is clockwise
    # from +y, so facing +x the left neighbour is +y (node 9), the right one -y (node 1)
    slots = _slots([("turn", "left", -1, -1, -1, 0), ("stop", "none", -1, -1, -1, 0)])
    nbr, mask = jnp.asarray(houses.nbr[0, 5]), jnp.asarray(houses.nbr_mask[0, 5])
    pol = Pol.ModularPolicy()
    params = Pol.NavigatorParams(dist=hm.dist[None], next_hop=hm.next_hop[None], vp_mask=hm.vp_mask[None],
                                 vp_pos=jnp.asarray(houses.vp_pos), near=hm.near[None], room=hm.room[None],
                                 present=jnp.zeros((1, 12, 36, Det.KEYS), jnp.uint8))
    cands = jax.jit(pol._candidates)(params, 0, 5, jnp.float32(math.pi / 2), nbr, mask)
    advance = jax.jit(lambda m, c: PL.advance(hm, slots, m, c, PL.PlannerConfig()))
    score = jax.jit(lambda m: PL.score(cands, slots, hm, m))
    mem = advance(PL.init_memory(12), cands)
    assert int(mem.direction) == P.DIRECTION_INDEX["left"] and int(mem.subgoal) == 1
    s = np.asarray(score(mem))
    assert int(nbr[s[:-1].argmax()]) == 9
    assert s[-1] == -np.inf  # the bare stop is not yet done: it needs the next move first
    mem2 = advance(mem.replace(last_node=jnp.int32(5)), cands.replace(here=jnp.int32(9)))
    assert int(mem2.subgoal) == 2 and np.asarray(score(mem2))[-1] > 0


def test_policy_jits_once_over_a_batch():
    houses = _grid_house()
    near = np.zeros((1, 12, Det.KEYS), np.float32)
    near[0, 7, RED_CHAIR] = 1.0
    params = Pol.NavigatorParams(dist=jnp.asarray(houses.dist), next_hop=jnp.asarray(houses.next_hop),
                                 vp_mask=jnp.asarray(houses.vp_mask), vp_pos=jnp.asarray(houses.vp_pos),
                                 near=jnp.asarray(near), room=jnp.full((1, 12, C.NUM_ROOM_TYPES), 1 / 11.0),
                                 present=jnp.zeros((1, 12, 36, Det.KEYS), jnp.uint8))
    pol = Pol.ModularPolicy()
    world = Pol.world_of(houses)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def run(params, ep, instr):
        return Pol.run_episodes(pol, params, world, ep, instr, jax.random.PRNGKey(0))

    def episodes(starts):
        b = len(starts)
        return jax.tree_util.tree_map(jnp.asarray, dataset.Episodes(
            house=np.zeros(b, np.int32), start=np.array(starts, np.int32), goal=np.full(b, 7, np.int32),
            path=np.tile(np.array(starts, np.int32)[:, None], (1, 4)), path_len=np.ones(b, np.int32),
            heading=np.zeros(b, np.float32), distance=np.zeros(b, np.float32), path_id=np.arange(b, dtype=np.int32)))

    instr, _ = Pol.instruction_of(["Walk to the red chair and stop."] * 3, np.zeros(3, np.int32))
    for starts in ([0, 4, 8], [1, 2, 3]):
        traj, tlen = run(params, episodes(starts), instr)
        chex.assert_shape(traj, (3, 16))
        final = np.asarray(traj)[np.arange(3), np.asarray(tlen) - 1]
        np.testing.assert_array_equal(final, 7)  # every one ends at the chair
        d = np.asarray(houses.dist[0])
        np.testing.assert_allclose([sum(d[a, b] for a, b in zip(t[:n - 1], t[1:n])) for t, n in
                                    zip(np.asarray(traj), np.asarray(tlen))], d[starts, 7], rtol=1e-5)
    # bad input: instructions that parse to no sub-goal take the stated fallback (stop at once), same program
    instr, parses = Pol.instruction_of(["", "Sashay about.", "Walk to the red chair and stop."], np.zeros(3, np.int32))
    assert parses[0].empty and parses[1].empty and parses[1].unknown_words == ("sashay",)
    traj, tlen = run(params, episodes([0, 4, 8]), instr)
    np.testing.assert_array_equal(np.asarray(tlen)[:2], 1)
    assert int(np.asarray(traj)[2, int(tlen[2]) - 1]) == 7


# ----------------------------------------------------------------------------- end to end on tiny


def test_ground_truth_variant_succeeds_on_a_hand_checked_tiny_episode():
    """tiny, second val_unseen house (checked on its top-down map): from hallway viewpoint 7 facing +y, "Walk forward
    into the kitchen and stop next to the grey fridge." The grey fridge is the only fridge of the house; viewpoint 24,
    0.95 m from it, is the goal."""
    ds = dataset.build(dataset.get_config("tiny", with_features=False, with_language=False))
    houses = ds.houses
    h = int(np.nonzero(ds.house_split == "val_unseen")[0][1])
    fridge = np.nonzero(np.asarray(houses.obj_mask[h]) & (np.asarray(houses.obj_class[h]) == C.OBJECT_INDEX["fridge"]))[0]
    assert len(fridge) == 1 and int(houses.obj_colour[h, fridge[0]]) == C.COLOUR_INDEX["gray"]
    one = jax.tree_util.tree_map(lambda x: x[h: h + 1], houses)
    tables = Det.compute_tables(one, Det.DetectorConfig(resolution=16), progress=False, which=("ground_truth",))
    params = Pol.make_params(one, tables["ground_truth"])
    start, goal = 7, 24
    text = "Walk forward into the kitchen and stop next to the grey fridge."
    instr, parses = Pol.instruction_of([text], [0])
    assert [s.slots() for s in parses[0].subgoals] == [
        ("enter", "straight", -1, -1, C.ROOM_INDEX["kitchen"], 0),
        ("stop", "none", C.COLOUR_INDEX["gray"], C.OBJECT_INDEX["fridge"], -1, 0)]
    path = np.asarray(houses.next_hop[h])
    ref = [start]
    while ref[-1] != goal:
        ref.append(int(path[ref[-1], goal]))
    ep = dataset.Episodes(house=np.zeros(1, np.int32), start=np.array([start], np.int32),
                          goal=np.array([goal], np.int32), path=np.array([ref + [goal] * (8 - len(ref))], np.int32),
                          path_len=np.array([len(ref)], np.int32), heading=np.zeros(1, np.float32),
                          distance=np.array([houses.dist[h, start, goal]], np.float32), path_id=np.zeros(1, np.int32))
    # through the one evaluator's decoder (greedy, seed-vmapped params), as every learned agent is scored
    arrays = data_lib.SplitArrays(episodes=to_device(ep), tokens=instr.tokens, goal_known=jnp.ones(1, bool),
                                  slots=instr.slots)
    eval_fn = EV.make_eval_fn(Pol.ModularPolicy(), Pol.ENV, "greedy", learned=True)
    stacked = jax.tree_util.tree_map(lambda x: x[None], params)
    traj, tlen = EV.decode_split(eval_fn, stacked, Pol.world_of(one), arrays, batch_size=1)
    m = metrics.batch_metrics(to_device(one), to_device(ep), jnp.asarray(traj[0]), jnp.asarray(tlen[0]))
    assert float(m["SR"][0]) == 1.0, (np.asarray(traj)[0, 0, : int(tlen[0, 0])], ref)


def test_open_class_landmark_is_matched_by_no_detector():
    """An open-class landmark ("the fireplace", "the red pillar": obj = parser.OPEN_OBJECT) gets no detector key, so
    tier 1 locates its sub-goal by its room alone (and its colour alone does not stand for it)."""
    red = C.COLOUR_INDEX["red"]
    assert not np.asarray(Det.key_mask(np.int32(P.OPEN_OBJECT), np.int32(red))).any()
    assert not np.asarray(Det.key_mask(np.int32(P.OPEN_OBJECT), np.int32(-1))).any()
    assert np.asarray(Det.key_mask(np.int32(-1), np.int32(red))).sum() == C.NUM_OBJECT_CLASSES  # "the red one"
    houses = _grid_house()
    near = np.ones((12, Det.KEYS), np.float32)
    parse = P.parse("Walk past the red pillar, walk past the statue in the kitchen and stop.")
    assert [s.obj for s in parse.subgoals] == [P.OPEN_OBJECT, P.OPEN_OBJECT, -1]
    slots = jax.tree_util.tree_map(lambda x: jnp.asarray(x[0]), P.to_slots([parse], 4))
    _, located = PL._node_probs(_house_map(houses, near), slots, jnp.zeros((C.NUM_ROOM_TYPES,)))
    assert np.asarray(located).tolist() == [False, True, False, False]  # the kitchen locates the second one
