"""Issue 12's proof that the refactor changed no number: tiny seeded runs against the fixture recorded before it.

Every learned model / forcing mode / RL option of ``refactor_fixture.CASES`` trains a few iterations and decodes
val_unseen (greedy, beam, progress); the baselines run on the same episodes. Trajectories must be identical
(SHA-1), metrics equal, losses and the parameter checksum equal up to float32 rounding of a reordered reduction.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import refactor_fixture as fx

RECORDED = json.loads(fx.FIXTURE.read_text())
# Numbers the refactor changed on purpose: {path: {"value": the new numbers, "why": the fix}}. Everything else must
# reproduce the numbers recorded before the refactor.
CHANGED = RECORDED.get("changed", {})


def _expected(path: str, recorded: dict) -> dict:
    if path in CHANGED:
        print(f"{path}: changed on purpose: {CHANGED[path]['why']}")
        return CHANGED[path]["value"]
    return recorded


def _same(got: dict, want: dict, what: str):
    assert got["traj_sha"] == want["traj_sha"], f"{what}: trajectories changed"
    for k, v in want["metrics"].items():
        np.testing.assert_allclose(got["metrics"][k], v, rtol=1e-6, atol=1e-9, err_msg=f"{what} {k}")


@pytest.fixture(scope="module")
def data():
    return fx._data()


@pytest.mark.parametrize("case", fx.CASES, ids=[c[0] for c in fx.CASES])
def test_case_reproduces_the_fixture(case, data):
    got, want = fx.compute_case(*case, data=data), RECORDED["cases"][case[0]]
    for it, (g, w) in enumerate(zip(got["losses"], want["losses"])):
        assert set(g) == set(w), f"iteration {it}: loss terms {sorted(g)} != {sorted(w)}"
        for k in w:
            np.testing.assert_allclose(g[k], w[k], rtol=1e-5, atol=1e-6, err_msg=f"iteration {it} {k}")
    np.testing.assert_allclose(got["param_sum"], want["param_sum"], rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(got["param_sumsq"], want["param_sumsq"], rtol=1e-6)
    for dec, w in want["decode"].items():
        path = f"cases/{case[0]}/decode/{dec}"
        _same(got["decode"][dec], _expected(path, w), path)


def test_baselines_reproduce_the_fixture(data):
    got = fx.compute_baselines(data)
    for name, w in RECORDED["baselines"].items():
        path = f"baselines/{name}"
        _same(got[name], _expected(path, w), path)


def test_changed_numbers_say_why():
    for path, entry in CHANGED.items():
        assert len(entry["why"]) > 40 and entry["value"]["traj_sha"], path
