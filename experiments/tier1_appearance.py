"""Tier 1's rendered detectors on appearance v1 vs v2 houses of the same seeds: does colour thresholding still find
the objects on v2's per-room colours and patterns, and what tells the room there?

    python -m experiments.tier1_appearance [--houses 3] [--out docs/results_tier1_appearance.md]

For each appearance, the ground-truth and classical detectors run on every viewpoint's panorama
(``detectors.compute_tables``) and the classical one is scored against the ground truth
(``detectors.detection_scores``: precision / recall of key, class and colour presence per view, key nearness per
viewpoint, room accuracy per viewpoint), with the room told by the floor colour (``room_cue="floor"``, v1's) and, on
v2, by the furniture it detected (``room_cue="objects"``). Writes ``--out`` and JSON beside it.
"""

from __future__ import annotations

import argparse
import datetime
import sys
from pathlib import Path

import jax

from vlnjax import cli, fileio
from vlnjax.agents.modular import detectors as Det
from vlnjax.env.world import house as house_lib


def run(n_houses: int = 3, progress: bool = True) -> dict:
    out = {}
    for app in ("v1", "v2"):
        hs = house_lib.pad_houses([house_lib.generate_house((0, 1, i), appearance=app) for i in range(n_houses)])
        for cue in ("floor", "objects") if app == "v2" else ("floor",):
            t = Det.compute_tables(hs, Det.DetectorConfig(room_cue=cue), progress=progress)
            out[f"{app}/{cue}"] = Det.detection_scores(t["classical"], t["ground_truth"], hs.vp_mask)
    return out


def markdown(res: dict, n_houses: int) -> str:
    lines = ["# Tier 1's classical detector on appearance v1 and v2", "",
             f"`python -m experiments.tier1_appearance --houses {n_houses}` on {jax.devices()[0].device_kind} "
             f"({datetime.date.today().isoformat()}): {n_houses} generated houses per appearance (the same seeds), the "
             "classical detector (colour thresholding + blob sizes; room by floor colour or by the furniture it "
             "detected) scored against the ground-truth detector.", "",
             "| appearance / room cue | key P / R | class P / R | colour P / R | near P / R | room acc |",
             "|---|---:|---:|---:|---:|---:|"]
    for name, s in res.items():
        cells = " | ".join(f"{100 * s[k][0]:.1f} / {100 * s[k][1]:.1f}" for k in ("key", "class", "colour", "near"))
        lines.append(f"| {name} | {cells} | {100 * s['room_acc']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.tier1_appearance", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--houses", type=cli.nonneg_int, default=3)
    p.add_argument("--out", default="docs/results_tier1_appearance.md", type=cli.output_file)
    args = p.parse_args(argv)
    res = run(max(args.houses, 1))
    md = markdown(res, max(args.houses, 1))
    print(md)
    fileio.write_text(args.out, md, "tier 1 appearance report")
    fileio.write_json(Path(args.out).with_suffix(".json"), res, "tier 1 appearance JSON", indent=1)
    return res


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
