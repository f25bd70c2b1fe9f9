"""Language statistics of a synthetic benchmark: ``python -m experiments.dataset_report --config r2r [--out DIR]``.

Prints (Markdown) the vocabulary size, instruction length statistics, the shares of instructions
naming a room / a coloured landmark / the goal's room in the final clause, words per path metre,
five example instructions with their paths, and saves a top-down map PNG of one house with one
episode's path (``vlnjax.report.maps.top_down_map``; ``--no-map`` skips it).
Writes ``report.md`` (+ ``map.png``) under ``--out`` (default ``runs/dataset_report/<config>``).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from vlnjax import cli, fileio
from vlnjax.env import constants as C
from vlnjax.env.language import speaker
from vlnjax.env.language import tokenizer as tok_lib
from vlnjax.env.language.lexicon import encode_nested
from vlnjax.env.world import dataset
from vlnjax.report import maps

R2R_REFERENCE = "R2R (Anderson et al. 2018): vocabulary ~3.1k words, mean 29 words per instruction, 3 per path"


def language_stats(ds, cfg: speaker.SpeakerConfig) -> dict:
    """Generate every split's instructions and measure them. Returns a dict (also holds the texts)."""
    t0 = time.perf_counter()
    texts, infos = {}, {}
    for s, ep in ds.splits.items():
        texts[s], infos[s] = speaker.generate_instructions(ds.houses, ep, cfg, return_info=True)
    gen_s = time.perf_counter() - t0
    n_paths = sum(ep.size for ep in ds.splits.values())
    vocab = tok_lib.build_vocab(texts["train"])
    out = {"generate_s": gen_s, "paths": n_paths, "vocab": vocab, "texts": texts, "infos": infos, "splits": {}}
    for s, ep in ds.splits.items():
        ann = speaker.annotate(texts[s], ds.houses, ep)
        words = ann["words"].astype(np.float64)
        _, _, st = encode_nested(vocab, texts[s], name=s, report=False)
        out["splits"][s] = {
            "paths": ep.size,
            "instructions": int(words.size),
            "words_mean": float(words.mean()),
            "words_std": float(words.std()),
            "words_min": int(words.min()),
            "words_max": int(words.max()),
            "words_pct": {p: float(np.percentile(words, p)) for p in (5, 25, 50, 75, 95)},
            "names_room": float(ann["names_room"].mean()),
            "names_landmark": float(ann["names_landmark"].mean()),
            "final_names_goal_room": float(ann["final_names_goal_room"].mean()),
            "words_per_metre": float((words / np.asarray(ep.distance)[:, None]).mean()),
            "landmark_unique_share": _unique_share(ds.houses, ep, infos[s]),
            "unknown": st.unknown,
            "unknown_distinct": len(st.unknown_words),
            "truncated": st.truncated,
        }
    return out


def _unique_share(houses, ep, infos) -> float:
    """Share of object mentions whose class + colour is unique in the house."""
    hits, total = 0, 0
    for i, row in enumerate(infos):
        h = int(ep.house[i])
        m = houses.obj_mask[h]
        keys = list(zip(houses.obj_class[h][m].tolist(), houses.obj_colour[h][m].tolist()))
        idx = {o: j for j, o in enumerate(np.nonzero(m)[0].tolist())}
        for info in row:
            for o, coloured in zip(info.landmarks, info.coloured):
                if coloured:
                    total += 1
                    hits += keys.count(keys[idx[o]]) == 1
    return hits / max(total, 1)


def path_description(ds, ep, i: int) -> str:
    h = int(ep.house[i])
    nodes = ep.path[i, : ep.path_len[i]].tolist()
    rooms = []
    for v in nodes:
        r = int(ds.houses.vp_room[h, v])
        rooms.append(C.ROOM_TYPES[int(ds.houses.room_type[h, r])] if r >= 0 else "?")
    return " -> ".join(f"{v} ({r})" for v, r in zip(nodes, rooms))


def save_map(ds, ep, i: int, path: Path) -> str:
    """Top-down map PNG of episode i's house and path; returns the Markdown line that shows it."""
    h = int(ep.house[i])
    nodes = np.asarray(ep.path[i, : ep.path_len[i]])
    fig = maps.top_down_map(ds.houses.index(h), path=nodes, figsize=(9, 7),
                            title=f"{ds.config.name}: house {h} ({ds.house_split[h]}), path {int(ep.path_id[i])}")
    fileio.save_figure(fig, path, "map", dpi=120, bbox_inches="tight")
    return f"![top-down map]({path.name}) — house {h}, path {int(ep.path_id[i])} (example 1)."


def report_markdown(ds, cfg: speaker.SpeakerConfig, stats: dict, map_line: str, examples: list[int]) -> str:
    lines = [
        f"# Instructions of `{ds.config.name}`",
        "",
        f"Speaker: `{cfg}`",
        "",
        f"Generated {stats['paths']} paths x {cfg.num_instructions} instructions in {stats['generate_s']:.1f} s "
        f"({stats['paths'] / max(stats['generate_s'], 1e-9):.0f} paths/s, host CPU).",
        "",
        f"Vocabulary (train only, with 4 specials): **{len(stats['vocab'])}** tokens. {R2R_REFERENCE}.",
        "",
        "| split | paths | instr. | words mean (std) | p5 / p25 / p50 / p75 / p95 | min-max | names room | coloured landmark "
        "| final clause names goal room | words / path metre | landmarks unique in house | unk (distinct) | truncated |",
        "|---|---:|---:|---|---|---|---:|---:|---:|---:|---:|---|---:|",
    ]
    for s, r in stats["splits"].items():
        p = r["words_pct"]
        lines.append(
            f"| {s} | {r['paths']} | {r['instructions']} | {r['words_mean']:.1f} ({r['words_std']:.1f}) | "
            f"{p[5]:.0f} / {p[25]:.0f} / {p[50]:.0f} / {p[75]:.0f} / {p[95]:.0f} | {r['words_min']}-{r['words_max']} | "
            f"{r['names_room']:.1%} | {r['names_landmark']:.1%} | {r['final_names_goal_room']:.1%} | "
            f"{r['words_per_metre']:.2f} | {r['landmark_unique_share']:.1%} | {r['unknown']} ({r['unknown_distinct']}) | {r['truncated']} |"
        )
    lines += ["", "## Examples (train)", ""]
    ep = ds.splits["train"]
    for n, i in enumerate(examples, 1):
        lines.append(f"{n}. path {int(ep.path_id[i])}, house {int(ep.house[i])}, {float(ep.distance[i]):.1f} m, "
                     f"start heading {np.degrees(float(ep.heading[i])):.0f} deg: {path_description(ds, ep, i)}")
        for t in stats["texts"]["train"][i]:
            lines.append(f"   - {t}")
    lines += ["", "## Map", "", map_line, ""]
    return "\n".join(lines)


def main(argv=None):
    ap = cli.ArgumentParser(prog="python -m experiments.dataset_report", description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="small", choices=sorted(dataset.CONFIGS))
    ap.add_argument("--out", default=None, type=cli.output_dir,
                    help="output folder (default runs/dataset_report/<config>)")
    ap.add_argument("--seed", type=cli.nonneg_int, default=0, help="speaker seed")
    ap.add_argument("--difficulty", type=cli.fraction, default=0.5, help="speaker difficulty in [0, 1]")
    ap.add_argument("--no-map", action="store_true")
    args = ap.parse_args(argv)
    fields = {f.name for f in dataclasses.fields(dataset.DatasetConfig)}
    extras = {k: False for k in ("with_features", "with_language") if k in fields}  # not needed here
    ds = dataset.build(dataset.get_config(args.config, **extras), progress=True)
    cfg = dataclasses.replace(speaker.SpeakerConfig(), seed=args.seed, difficulty=args.difficulty)
    stats = language_stats(ds, cfg)
    out = Path(args.out or Path("runs") / "dataset_report" / args.config)
    ep = ds.splits["train"]
    examples = np.linspace(0, ep.size - 1, 5).astype(int).tolist()
    map_line = "_Map skipped (--no-map)._" if args.no_map else save_map(ds, ep, examples[0], out / "map.png")
    md = report_markdown(ds, cfg, stats, map_line, examples)
    print(md)
    fileio.write_text(out / "report.md", md, "report")
    stats["vocab"].save(out / "vocab.json")
    print(f"\nwrote {out / 'report.md'}" + (f" and {out / 'map.png'}" if (out / "map.png").exists() else ""))
    return stats


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
