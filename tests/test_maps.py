"""Top-down maps: the drawn path goes through the viewpoints of the trajectory, in order; rooms and walls drawn."""

from __future__ import annotations

import numpy as np

from vlnjax.env.world import graph
from vlnjax.env.world import house as house_lib
from vlnjax.report import maps


def _labelled_line(fig, label):
    for ax in fig.axes:
        for line in ax.lines:
            if line.get_label() == label:
                return np.asarray(line.get_xydata())
    raise AssertionError(f"no line labelled {label!r}; have {[l.get_label() for a in fig.axes for l in a.lines]}")


def test_top_down_map_draws_the_paths_through_their_viewpoints(tmp_path):
    hs = house_lib.pad_houses([house_lib.generate_house((5, 0, 0))])
    nodes = np.nonzero(np.asarray(hs.vp_mask[0]))[0]
    path = graph.shortest_path(np.asarray(hs.next_hop[0]), int(nodes[0]), int(nodes[-1]))
    assert len(path) >= 2
    fig = maps.top_down_map(hs, path=[(path, "tab:green", "reference"), (path[:2], "tab:red", "agent")], title="t")
    xy = np.asarray(hs.vp_pos[0])[:, :2]
    np.testing.assert_allclose(_labelled_line(fig, "reference"), xy[path], atol=1e-5)
    np.testing.assert_allclose(_labelled_line(fig, "agent"), xy[path[:2]], atol=1e-5)
    ax = fig.axes[0]
    assert len(ax.patches) >= int(np.asarray(hs.room_mask[0]).sum())  # one patch per room at least
    assert ax.get_title() == "t"
    out = tmp_path / "map.png"
    fig.savefig(out, dpi=40)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
