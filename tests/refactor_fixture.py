"""The refactor fixture (issue 12): tiny seeded runs whose numbers must not change when code moves.

``python tests/refactor_fixture.py --write`` records ``tests/data/refactor_fixture.json`` from the current code;
``tests/test_refactor_fixture.py`` recomputes every case and compares. Each case trains a tiny model a few
iterations (one forcing mode / RL option each), then decodes val_unseen with a decoder; recorded: the per-iteration
losses, a checksum of the final parameters (sum and sum of squares of every leaf, float64), the trajectories'
SHA-1 and the official metrics. The baselines record their trajectories and metrics.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import trainlib  # noqa: E402

from vlnjax.agents import baselines  # noqa: E402
from vlnjax.train import configs  # noqa: E402
from vlnjax.train import evaluate as eval_lib  # noqa: E402
from vlnjax.train import train as T  # noqa: E402

FIXTURE = Path(__file__).resolve().parent / "data" / "refactor_fixture.json"
ITERATIONS = 3
# (case, named config, overrides, decoders)
CASES = (
    ("seq2seq_lowlevel_teacher", "seq2seq_lowlevel_tiny", ("forcing=teacher", "lr=1e-4"), ("greedy",)),
    ("follower_student", "follower_tiny", ("forcing=student", "lr=1e-4"), ("greedy",)),
    ("smna_room_mixed", "smna_room_ht_tiny", ("forcing=mixed", "lr=1e-3"), ("greedy", "beam", "progress")),
    ("cma_panoramic_argmax", "cma_panoramic_tiny", ("forcing=argmax", "lr=1e-4"), ("greedy",)),
    ("follower_rl", "follower_rl_tiny", ("forcing=teacher", "lr=1e-4"), ("greedy",)),
)
DECODE_OPTIONS = {"beam": {"beam_width": 3, "progress_weight": 0.5, "length_penalty": 0.5}, "progress": {"threshold": 0.05}}


def _data():
    return trainlib.subset(trainlib.tiny_data(), val_unseen=24)


def _sha(*arrays) -> str:
    h = hashlib.sha1()
    for a in arrays:
        h.update(np.ascontiguousarray(np.asarray(a)).tobytes())
    return h.hexdigest()


def _metrics(per_seed) -> dict:
    return {k: float(v) for k, v in per_seed[0].items()}


def compute_case(case, config, overrides, decoders, data=None) -> dict:
    data = data or _data()
    cfg = configs.get_config(config, [*overrides, f"iterations={ITERATIONS}", "seeds=0", "eval_every=0"])
    fns, agent_cfg = T.make_agent(cfg, data)
    tables, train = data.world(cfg.blank_vision), data.arrays(cfg.train_split, cfg.blank_language)
    state = T.init_train_state(cfg, data, fns, tables, train, agent_cfg)
    step = T.make_train_step(cfg, data, fns, agent_cfg)
    losses = []
    for _ in range(ITERATIONS):
        state, m = step(state, tables, train)
        losses.append({k: float(np.asarray(v)[0]) for k, v in m.items() if k not in ("iteration",)})
    leaves = [np.asarray(x, np.float64) for x in jax.tree_util.tree_leaves(state.params)]
    out = {"losses": losses, "param_sum": float(sum(x.sum() for x in leaves)),
           "param_sumsq": float(sum((x * x).sum() for x in leaves)), "decode": {}}
    for dec in decoders:
        policy, env = T.policy_and_env(cfg, fns, agent_cfg)
        res = eval_lib.evaluate(policy, state.params, env, data, "val_unseen", decode=dec,
                                batch_size=cfg.eval_batch_size, **DECODE_OPTIONS.get(dec, {}))
        out["decode"][dec] = {"traj_sha": _sha(res.traj, res.traj_len), "metrics": _metrics(res.per_seed)}
    return out


def compute_baselines(data=None) -> dict:
    data = data or _data()
    out = {}
    for name, (_, policy, env) in baselines.BASELINES.items():
        res = eval_lib.evaluate(policy, None, env, data, "val_unseen", seeds=(0,))
        out[name] = {"traj_sha": _sha(res.traj[0], res.traj_len[0]), "metrics": _metrics(res.per_seed)}
    return out


def compute_all() -> dict:
    data = _data()
    out = {"cases": {c[0]: compute_case(*c, data=data) for c in CASES}, "baselines": compute_baselines(data)}
    return out


if __name__ == "__main__":
    if "--write" in sys.argv:
        FIXTURE.parent.mkdir(parents=True, exist_ok=True)
        FIXTURE.write_text(json.dumps(compute_all(), indent=1, sort_keys=True) + "\n")
        print(f"wrote {FIXTURE}")
