"""The top-down map helper writes a readable PNG."""

from __future__ import annotations

import numpy as np

from vlnjax.env.world import house as house_lib
from vlnjax.report import maps


def test_top_down_map_writes_png(tmp_path):
    hs = house_lib.pad_houses([house_lib.generate_house((5, 0, 0))])
    nh = np.asarray(hs.next_hop[0])
    nodes = np.nonzero(np.asarray(hs.vp_mask[0]))[0]
    a, b = int(nodes[0]), int(nodes[-1])
    path = [a]
    while path[-1] != b:
        path.append(int(nh[path[-1], b]))
    fig = maps.top_down_map(hs, path=[(path, "tab:green", "reference"), (path[:2], "tab:red", "agent")], title="t")
    out = tmp_path / "map.png"
    fig.savefig(out, dpi=40)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    one = maps.top_down_map(house_lib.pad_houses([house_lib.generate_house((5, 0, 1))]).index(0), path=[0, 1])
    one.savefig(tmp_path / "b.png", dpi=30)
    assert (tmp_path / "b.png").stat().st_size > 1000
