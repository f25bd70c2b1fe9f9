"""vlnjax.report.stats: Welch's t-test against hand-computed values and a t-table entry."""

from __future__ import annotations

import math

import pytest

from vlnjax.report import stats


def test_welch_by_hand():
    # a: mean 3, s^2 2.5 -> 0.5 per mean; b: mean 6, s^2 10 -> 2.0; t = -3 / sqrt(2.5); dof = 2.5^2 / (0.25/4 + 4/4)
    r = stats.welch([1, 2, 3, 4, 5], [2, 4, 6, 8, 10])
    assert r["diff"] == pytest.approx(-3.0)
    assert r["t"] == pytest.approx(-3 / math.sqrt(2.5))
    assert r["dof"] == pytest.approx(6.25 / 1.0625)
    assert 0.10 < r["p"] < 0.11  # two-sided, between the t-table's 0.10 (t 1.94) and 0.11 at dof ~5.9


def test_welch_t_table_and_symmetry():
    # equal variances and sizes: dof = n_a + n_b - 2 = 8; t = 3.00 -> two-sided p = 0.0171 (t-table, df 8)
    a, b = [0.41, 0.43, 0.40, 0.44, 0.42], [0.38, 0.39, 0.40, 0.37, 0.41]
    r = stats.welch(a, b)
    assert r["t"] == pytest.approx(3.0) and r["dof"] == pytest.approx(8.0)
    assert r["p"] == pytest.approx(0.0171, abs=2e-4)
    s = stats.welch(b, a)
    assert s["t"] == pytest.approx(-r["t"]) and s["p"] == pytest.approx(r["p"])
    assert "Welch's t = 3.00 (dof 8.0)" in stats.describe(r)


def test_welch_edge_cases():
    assert stats.welch([1, 1], [1, 1])["p"] == 1.0
    assert stats.welch([2, 2], [1, 1])["t"] == math.inf
    with pytest.raises(ValueError, match="at least 2"):
        stats.welch([1], [2])
    # one exact value: the one-sample t-test, t = (mean - c) / (s / sqrt(n)), dof n - 1
    r = stats.welch([0.40, 0.42, 0.44], [0.30])
    assert r["t"] == pytest.approx(0.12 / (0.02 / math.sqrt(3))) and r["dof"] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="finite"):
        stats.welch([1, float("nan")], [1, 2])
