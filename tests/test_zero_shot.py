"""Zero-shot navigator (tier 3): graph memory / cycles / backtracking and goal verification on a hand-built graph with
hand-built view embeddings, one compile for a batch, and the chat planner's validation against a loopback server."""

from __future__ import annotations

import http.server
import json
import math
import threading

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import make_graph_houses

from experiments import tiers

from vlnjax.agents.modular.detectors import KEYS, DetectionMaps
from vlnjax.agents.zero_shot import navigator as N
from vlnjax.agents.zero_shot import planner as PLN
from vlnjax.agents.zero_shot import policy as Z
from vlnjax.env import constants as C
from vlnjax.env.graph_nav import geometry as geo
from vlnjax.env.language import parser as P
from vlnjax.env.world import dataset

# 0 - 1 - 2        node 2: a dead end that looks promising from 0 and 1
# |   |
# 3   6            node 6: a frontier worse than 3
# |
# 4 - 5            node 5: the goal (every view matches the stop clause)
POS = [(0, 0), (2, 0), (4, 0), (0, -2), (0, -4), (2, -4), (2, 2)]
EDGES = [(0, 1), (1, 2), (0, 3), (3, 4), (4, 5), (1, 6)]
TOWARD = {(0, 1): 0.6, (0, 3): 0.4, (1, 2): 0.55, (1, 6): 0.3, (3, 4): 0.5, (4, 5): 0.5}  # sim of the view a -> b
GOAL = 5
D = 4


def _vec(s):
    return np.array([s, math.sqrt(1 - s * s), 0.0, 0.0], np.float32)


@pytest.fixture(scope="module")
def scene():
    houses = make_graph_houses([([(x, y, 1.5) for x, y in POS], EDGES)])
    v = houses.vp_mask.shape[1]
    emb = np.zeros((1, v, C.NUM_VIEWS, D), np.float32)
    emb[..., 2] = 1.0  # background: orthogonal to the query
    for (a, b), s in list(TOWARD.items()) + [((b, a), 0.1) for a, b in TOWARD]:
        d = np.subtract(POS[b], POS[a])
        view = int(geo.view_index(geo.wrap(jnp.arctan2(d[0], d[1])), 0.0))
        emb[0, a, view] = _vec(s)
    emb[0, GOAL] = _vec(1.0)
    plan = (P.SubGoal("stop", "none", C.COLOUR_INDEX["red"], C.OBJECT_INDEX["chair"], -1, 0, ""),)
    keys = Z.phrase_keys([plan])
    params = Z.make_params(houses, emb, np.array([[1.0, 0, 0, 0]], np.float32))  # the query: axis 0
    return houses, params, plan, keys


def _episodes(starts):
    b = len(starts)
    return jax.tree_util.tree_map(jnp.asarray, dataset.Episodes(
        house=np.zeros(b, np.int32), start=np.array(starts, np.int32), goal=np.full(b, GOAL, np.int32),
        path=np.tile(np.array(starts, np.int32)[:, None], (1, 4)), path_len=np.ones(b, np.int32),
        heading=np.zeros(b, np.float32), distance=np.zeros(b, np.float32), path_id=np.arange(b, dtype=np.int32)))


CFG = N.NavigatorConfig(lookahead=0.0, travel_cost=0.0, stop_threshold=0.9, advance_threshold=0.9,
                        direction_bonus=0.0)


@pytest.fixture(scope="module")
def run(scene):
    houses, params, _, _ = scene
    world = Z.world_of(houses)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def go(params, ep, instr):
        return Z.run_episodes(Z.ZeroShotPolicy(CFG), params, world, ep, instr, jax.random.PRNGKey(0))

    return go


def _walk(traj, tlen):
    return [int(x) for x in np.asarray(traj)[: int(tlen)]]


def test_never_revisits_to_explore_and_backtracks_to_the_best_frontier(scene, run):
    houses, params, plan, enc = scene
    instr = Z.instruction_of([plan] * 2, enc, [0, 0])
    traj, tlen, extras = run(params, _episodes([0, 0]), instr)
    walk = _walk(traj[0], tlen[0])
    # 0 -> 1 -> 2 (dead end) -> back through 1, 0 to the best frontier 3 (0.4 > 6's 0.3), -> 4 -> 5, stop there
    assert walk == [0, 1, 2, 1, 0, 3, 4, 5], walk
    firsts = [n for i, n in enumerate(walk) if n not in walk[:i]]
    assert firsts == [0, 1, 2, 3, 4, 5]  # every exploration step enters a new node
    np.testing.assert_array_equal(np.asarray(extras["backtracks"])[:, 0].sum(), 2.0)  # the two steps back
    live = np.arange(extras["backtracks"].shape[0]) < 8  # 7 moves + STOP
    back = np.asarray(extras["backtracks"])[:, 0] > 0
    assert list(np.nonzero(back & live)[0]) == [2, 3]  # steps 2 -> 1 and 1 -> 0
    # the same batch again from other starts: the second call reuses the program (assert_max_traces)
    traj, tlen, _ = run(params, _episodes([4, 6]), instr)
    assert _walk(traj[0], tlen[0]) == [4, 5]  # 5 is adjacent and looks best; verified there
    w = _walk(traj[1], tlen[1])
    assert w[-1] == GOAL and len(set(w)) == len(w) - w.count(1) + 1  # only the backtrack through 1 repeats


def test_goal_verification_and_the_ablations(scene):
    houses, params, plan, enc = scene
    world = Z.world_of(houses)
    instr = Z.instruction_of([plan], enc, [0])

    def walk(cfg, start=0):
        traj, tlen, _ = jax.jit(lambda p: Z.run_episodes(Z.ZeroShotPolicy(cfg), p, world, _episodes([start]),
                                                         instr, jax.random.PRNGKey(0)))(params)
        return _walk(traj[0], tlen[0])

    # a threshold no view passes: it explores everything it can reach and stops when no frontier is left
    w = walk(CFG.__class__(**{**CFG.__dict__, "stop_threshold": 1.5}))
    assert set(w) == set(range(7)) and w.index(GOAL) < len(w) - 1
    # without memory the greedy walker dithers between the dead end and its neighbour until the budget
    w = walk(CFG.__class__(**{**CFG.__dict__, "memory": False}))
    assert w[:3] == [0, 1, 2] and len(w) == N.NavigatorConfig().step_budget + 1 and set(w) == {0, 1, 2}
    # without verification a bare pointer on the stop clause stops at once
    assert walk(CFG.__class__(**{**CFG.__dict__, "verify": False})) == [0]


def test_advance_and_direction_cue():
    """A free "turn left" arms its cue and waits for one move; a located sub-goal advances at its threshold."""
    g = 3
    goals = N.Goals(query=jnp.asarray(np.eye(g, D, dtype=np.float32)), located=jnp.array([False, True, True]),
                    direction=jnp.array([P.DIRECTION_INDEX["left"], 0, 0], jnp.int32),
                    mask=jnp.ones(g, bool), num=jnp.int32(3))
    cfg = N.NavigatorConfig(advance_threshold=0.5)
    mem = N.init_memory(5, 4)
    mem = N.advance(goals, mem, 0, jnp.array([0.0, 0.9, 0.0]), cfg)
    # the turn is done (cue armed); the landmark matches here but must wait for the move
    assert int(mem.subgoal) == 1 and int(mem.direction) == P.DIRECTION_INDEX["left"]
    mem = N.advance(goals, mem.replace(last_node=jnp.int32(0)), 2, jnp.array([0.0, 0.9, 0.0]), cfg)
    assert int(mem.subgoal) == 2 and int(mem.direction) == 0  # moved: the cue is spent, the landmark reached
    assert np.asarray(mem.path).tolist() == [0, 2, -1, -1, -1] and int(mem.path_len) == 2
    # never past the stop clause, however well it matches
    mem = N.advance(goals, mem.replace(last_node=jnp.int32(2)), 3, jnp.array([1.0, 1.0, 1.0]), cfg)
    assert int(mem.subgoal) == 2


def test_known_graph_distance_uses_only_visited_interiors(scene):
    houses, params, _, _ = scene
    sc = N.Scene(emb=params.emb[0], nbr=params.nbr[0], nbr_mask=params.nbr_mask[0], edge_len=params.edge_len[0])
    visited = jnp.zeros(7, bool).at[jnp.array([0, 1, 2])].set(True)
    d = np.asarray(N.known_dist(sc, visited, 2, 8))
    np.testing.assert_allclose(d[[2, 1, 0, 3, 6]], [0, 2, 4, 6, 4], rtol=1e-6)
    assert np.isinf(d[[4, 5]]).all()  # behind the unvisited node 3


def test_symbolic_encoder_matches_its_view_table():
    present = np.zeros((1, 2, C.NUM_VIEWS, KEYS), np.float32)
    red_chair = C.OBJECT_INDEX["chair"] * C.NUM_COLOURS + C.COLOUR_INDEX["red"]
    present[0, 0, 5, red_chair] = 1.0
    room = np.zeros((1, 2, C.NUM_ROOM_TYPES), np.float32)
    room[0, :, C.ROOM_INDEX["kitchen"]] = 1.0
    views = Z.symbolic_views(DetectionMaps(near=np.zeros((1, 2, KEYS)), present=present, room=room))
    plan = P.parse("Walk to the red chair in the kitchen and stop.").subgoals
    sg = Z.final_clause(plan)
    assert len(sg) == 1 and sg[0].action == "stop"  # "go to X and stop" is "stop at X"
    keys = Z.phrase_keys([plan])
    assert keys == [(C.OBJECT_INDEX["chair"], C.COLOUR_INDEX["red"], C.ROOM_INDEX["kitchen"])]
    q = Z.symbolic_table(keys)
    s = views[0] @ q[0]
    assert s[0, 5] == pytest.approx(1.0) and s[0, 5] > s[0, 4] > 0 and s[1].max() < s[0, 5]
    assert Z.subgoal_query(sg[-1]) == "a red chair in the kitchen"


# ----------------------------------------------------------------------------- planner adapter


class _Handler(http.server.BaseHTTPRequestHandler):
    replies: list = []
    seen: list = []

    def do_POST(self):  # noqa: N802 (http.server's name)
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        _Handler.seen.append(body)
        content = _Handler.replies.pop(0)
        raw = content if isinstance(content, bytes) else json.dumps(
            {"choices": [{"message": {"role": "assistant", "content": content}}]}).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(raw)))
        self.end_headers()
        self.wfile.write(raw)

    def log_message(self, *args):
        pass


@pytest.fixture(scope="module")
def server():
    srv = http.server.HTTPServer(("127.0.0.1", 0), _Handler)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    yield f"http://127.0.0.1:{srv.server_address[1]}/v1/chat/completions"
    srv.shutdown()


def _sg(action, direction="none", colour=None, obj=None, room=None):
    return {"action": action, "direction": direction, "colour": colour, "object": obj, "room": room}


def test_chat_planner_parses_valid_replies_and_falls_back_on_malformed_ones(server):
    text = "Walk into the kitchen and stop next to the grey fridge."
    good = json.dumps({"subgoals": [_sg("enter", room="kitchen"), _sg("stop", colour="gray", obj="fridge")]})
    bad = [
        "not json at all",
        json.dumps({"subgoals": [_sg("enter", room="kitchen")]}),  # no stop at the end
        json.dumps({"subgoals": [_sg("stop"), _sg("stop")]}),  # stop before the end
        json.dumps({"subgoals": [_sg("stop", colour="mauve")]}),  # colour outside the vocabulary
        json.dumps({"subgoals": [dict(_sg("stop"), extra=1)]}),  # unknown key
        json.dumps({"plan": []}),
        json.dumps({"subgoals": []}),
        b"{\"no\": \"choices\"}",  # not a chat-completions response
    ]
    _Handler.replies[:] = [good] + bad
    planner = PLN.ChatPlanner(server, model="test-model")
    plan = planner.plan(text)
    assert [s.slots() for s in plan] == [("enter", "none", -1, -1, C.ROOM_INDEX["kitchen"], 0),
                                         ("stop", "none", C.COLOUR_INDEX["gray"], C.OBJECT_INDEX["fridge"], -1, 0)]
    req = _Handler.seen[0]
    assert req["model"] == "test-model" and req["messages"][-1]["content"].endswith(text)
    assert req["response_format"]["json_schema"]["schema"] == PLN.REPLY_SCHEMA
    parsed = P.parse(text).subgoals
    for _ in bad:
        assert planner.plan(text) == parsed  # the parser's plan
    assert (planner.stats.requests, planner.stats.valid, planner.stats.fallbacks) == (1 + len(bad), 1, len(bad))
    for content in bad[:-1]:
        with pytest.raises(PLN.PlanReplyError):
            PLN.validate_reply(content)
    # an unreachable server is a fallback too, not a crash
    dead = PLN.ChatPlanner("http://127.0.0.1:9/v1/chat/completions", timeout_s=2.0)
    assert dead.plan(text) == parsed and dead.stats.fallbacks == 1
    with pytest.raises(ValueError, match="http"):
        PLN.ChatPlanner("ftp://example")


def test_bad_input_is_named(scene, capsys):
    houses, _, plan, keys = scene
    with pytest.raises(ValueError, match="phrase table"):
        Z.encode_plans([plan], [], [0])
    with pytest.raises(ValueError, match="does not match"):
        Z.make_params(houses, np.zeros((1, 7, 36, 4), np.float32), np.zeros((1, 5), np.float32))
    with pytest.raises(ValueError, match="here_rows"):
        N.NavigatorConfig(here_rows=(3,))
    assert tiers.main(["bogus=1"]) == 2 and "unknown key 'bogus'" in capsys.readouterr().err
    assert tiers.main(["splits=val_unseen"]) == 2 and "tuned on it" in capsys.readouterr().err


def test_open_class_landmark_is_matched_by_its_room_only():
    """"the statue in the kitchen": no phrase for a statue, so the target is the kitchen; "the statue" alone is free."""
    in_kitchen, alone, stop = P.parse("Walk past the white statue in the kitchen, walk past the statue and stop.").subgoals
    assert in_kitchen.open_landmark and in_kitchen.landmark == "statue"
    assert Z.target_key(in_kitchen) == (-1, -1, C.ROOM_INDEX["kitchen"]) and Z.target_key(alone) is None
    assert Z.subgoal_query(in_kitchen) == Z.subgoal_query(P.parse("Walk into the kitchen.").subgoals[0])


def test_tier_ordering_says_tie_within_the_seed_spread():
    from experiments import tiers

    def row(srs):
        return {"val_unseen": {"per_seed": [{"SR": s} for s in srs]}}

    report = {"tier1": {"modular, classical (colour + depth), visited only": row([0.270])},
              "tier2": {"learned": row([0.49, 0.50, 0.48, 0.51, 0.49])},
              "tier3": {"zero-shot, CLIP-style encoder": row([0.27, 0.29, 0.28, 0.26, 0.28])}}
    text = "\n".join(tiers.ordering_lines(report))
    assert "Measured order: learned > zero-shot ≈ modular" in text  # 27.6 vs 27.0: a tie (one-sample t, p > 0.05)
    report["tier3"]["zero-shot, CLIP-style encoder"] = row([0.35, 0.36, 0.34, 0.35, 0.36])
    assert "Measured order: learned > zero-shot > modular" in "\n".join(tiers.ordering_lines(report))


def test_tiers_cites_only_rows_of_its_benchmark(tmp_path):
    """Rows cited from another study's JSON must come from the same benchmark (dataset key); a file without a record
    is the earlier benchmark's. The CLIP encoder must be pretrained on houses of the dataset's appearance."""
    from experiments import modular as Mod
    from experiments import tiers
    from vlnjax.train import pretrain_clip as PC

    new = tiers.TiersConfig(dataset="small").dataset_config()
    old = tiers.TiersConfig(dataset="small", appearance="v1", features="semantic", speaker="v1").dataset_config()
    assert (new.appearance, new.features, new.speaker.version) == ("v2", "cnn", "v2") and new.key() != old.key()
    assert tiers.citable(Mod.dataset_record(new), new, "x.json")[0]
    ok, note = tiers.citable(Mod.dataset_record(old), new, "x.json")
    assert not ok and "not cited" in note and old.key() in note
    assert tiers.citable(None, old, "x.json")[0] and not tiers.citable(None, new, "x.json")[0]
    ok, note = tiers.citable(None, new, "x.json", stated=True)  # the caller's statement, said on the page
    assert ok and "statement" in note
    assert not tiers.citable(Mod.dataset_record(old), new, "x.json", stated=True)[0]  # a record wins
    # a training run's rows record the dataset its config builds: the tiers run's, for the same benchmark options
    from vlnjax.train import configs as configs_lib
    from vlnjax.train import train as T

    assert T.dataset_config(configs_lib.get_config("smna", ["dataset=small"])).key() == new.key()
    assert T.dataset_config(configs_lib.get_config(
        "smna", ["dataset=small", "appearance=v1", "features=semantic", "speaker=v1"])).key() == old.key()
    with pytest.raises(ValueError, match="appearance='v9'"):
        tiers.TiersConfig(appearance="v9")
    run = tmp_path / "clip"
    run.mkdir()
    (run / PC.RUN_FILE).write_text(json.dumps({"run": PC.ClipRunConfig(appearance="v1").to_dict()}))
    with pytest.raises(ValueError, match="pretrained on appearance 'v1' houses"):
        tiers.clip_encoders(tiers.TiersConfig(clip=str(run)), None, "v2")


def test_tiers_page_keeps_its_earlier_results(tmp_path):
    from experiments import tiers

    page = tmp_path / "results_tiers.md"
    assert tiers.earlier_section(page, "old") == []
    page.write_text("# The three tiers\n\nDevice: cpu.\n\n## val_unseen\n\n| a | b |\n")
    assert tiers.earlier_section(page, "") == []  # no title: a page without the section is replaced
    kept = tiers.earlier_section(page, "`semantic` features")
    assert kept[:2] == ["## Earlier results: `semantic` features", ""] and "### val_unseen" in kept
    assert "# The three tiers" not in kept and "Device: cpu." in kept
    page.write_text("# New\n\n## val_seen\n\n" + "\n".join(kept))
    assert tiers.earlier_section(page, "") == kept  # a rerun carries the section as it is
