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
        g = got["decode"][dec]
        assert g["traj_sha"] == w["traj_sha"], f"{dec}: trajectories changed"
        for k, v in w["metrics"].items():
            np.testing.assert_allclose(g["metrics"][k], v, rtol=1e-6, atol=1e-9, err_msg=f"{dec} {k}")


def test_baselines_reproduce_the_fixture(data):
    got = fx.compute_baselines(data)
    for name, w in RECORDED["baselines"].items():
        assert got[name]["traj_sha"] == w["traj_sha"], f"{name}: trajectories changed"
        for k, v in w["metrics"].items():
            np.testing.assert_allclose(got[name]["metrics"][k], v, rtol=1e-6, atol=1e-9, err_msg=f"{name} {k}")
