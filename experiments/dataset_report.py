"""Language statistics of a synthetic benchmark: ``python -m experiments.dataset_report --config r2r [--out DIR]``.

Prints (Markdown) the train instructions' statistics as R2R counts them (lower-cased alphabetic tokens: words
per instruction mean / sd / median / p90, sentences, vocabulary, words occurring >= 5 times, landmark mentions
per instruction) for the config's speaker and the other speaker on the same paths, next to R2R train's published
numbers (and, with ``--r2r FILE ...``, the same statistics computed from real R2R task files); then per split
the vocabulary size, length statistics, the shares of instructions naming a room / a coloured landmark / the
goal's room in the final clause, words per path metre, unknown and truncated tokens; three sample paths with
their instructions; and saves a top-down map PNG of one house with one episode's path
(``vlnjax.report.maps.top_down_map``; ``--no-map`` skips it).
Writes ``report.md`` (+ ``map.png``) under ``--out`` (default ``runs/dataset_report/<config>``).
"""

from __future__ import annotations

import dataclasses
import re
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from vlnjax import cli, fileio
from vlnjax.env import constants as C
from vlnjax.env.language import speaker
from vlnjax.env.language import tokenizer as tok_lib
from vlnjax.env.language.speaker import reading
from vlnjax.env.language.lexicon import encode_nested
from vlnjax.env.world import dataset
from vlnjax.report import maps

R2R_REFERENCE = ("R2R train (Anderson et al. 2018), counted as lower-cased alphabetic tokens: 2,548 distinct words, "
                 "mean 26.3 words per instruction, 3 per path")
# R2R train as counted here (lower-cased alphabetic tokens); landmark mentions need the files (--r2r).
R2R_TRAIN = {"instructions": 14039, "words_mean": 26.3, "words_sd": 11.7, "words_median": 24.0, "words_p90": 41.0,
             "sentences": 2.5, "vocabulary": 2548, "vocabulary_5": 966, "landmarks": None}
_ALPHA = re.compile(r"[a-z]+")
_ROWS = (("instructions", "instructions", "{:,.0f}"), ("words_mean", "words / instruction, mean", "{:.1f}"),
         ("words_sd", "words / instruction, sd", "{:.1f}"), ("words_median", "words / instruction, median", "{:.0f}"),
         ("words_p90", "words / instruction, 90th percentile", "{:.0f}"), ("sentences", "sentences / instruction", "{:.2f}"),
         ("vocabulary", "vocabulary (distinct words)", "{:,.0f}"), ("vocabulary_5", "words occurring >= 5 times", "{:,.0f}"),
         ("landmarks", "landmark mentions / instruction (objects, rooms, doors)", "{:.2f}"),
         ("generate_s", "generation time, all splits (s, one core)", "{:.1f}"))


def r2r_counts(texts: list[str]) -> dict:
    """R2R-style statistics of instructions (lower-cased alphabetic tokens)."""
    words = [_ALPHA.findall(t.lower()) for t in texts]
    n = np.array([len(w) for w in words], np.float64)
    counts = Counter(w for ws in words for w in ws)
    sentences = [len([x for x in re.split(r"[.!?]+", t) if _ALPHA.search(x.lower())]) for t in texts]
    return {"instructions": len(texts), "words_mean": float(n.mean()), "words_sd": float(n.std()),
            "words_median": float(np.median(n)), "words_p90": float(np.percentile(n, 90)),
            "sentences": float(np.mean(sentences)), "vocabulary": len(counts),
            "vocabulary_5": sum(1 for c in counts.values() if c >= 5),
            "landmarks": float(np.mean([reading.landmark_count(t) for t in texts]))}


def comparison_markdown(columns: dict[str, dict]) -> list[str]:
    """A statistics x source Markdown table ('-' where a source lacks a number)."""
    names = list(columns)
    lines = ["| statistic | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for key, label, fmt in _ROWS:
        vals = [columns[c].get(key) for c in names]
        if all(v is None for v in vals):
            continue
        lines.append(f"| {label} | " + " | ".join("-" if v is None else fmt.format(v) for v in vals) + " |")
    return lines


def language_stats(ds, cfg: speaker.SpeakerConfig) -> dict:
    """Generate every split's instructions and measure them. Returns a dict (also holds the texts)."""
    t0 = time.process_time()  # CPU seconds of this process (one core): the machine may be shared
    texts, infos = {}, {}
    for s, ep in ds.splits.items():
        texts[s], infos[s] = speaker.generate_instructions(ds.houses, ep, cfg, return_info=True)
    gen_s = time.process_time() - t0
    n_paths = sum(ep.size for ep in ds.splits.values())
    vocab = tok_lib.build_vocab(texts["train"])
    out = {"generate_s": gen_s, "paths": n_paths, "vocab": vocab, "texts": texts, "infos": infos, "splits": {},
           "r2r_counts": {**r2r_counts([t for row in texts["train"] for t in row]), "generate_s": gen_s}}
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


def other_speaker_counts(ds, cfg: speaker.SpeakerConfig) -> dict:
    """``r2r_counts`` of the train instructions of the other speaker version on the same paths (+ its time)."""
    other = dataclasses.replace(cfg, version="v1" if cfg.version == "v2" else "v2")
    t0 = time.process_time()
    texts = {s: speaker.generate_instructions(ds.houses, ep, other) for s, ep in ds.splits.items()}
    return {**r2r_counts([t for row in texts["train"] for t in row]), "generate_s": time.process_time() - t0}


def r2r_file_counts(paths) -> dict:
    """``r2r_counts`` of every instruction in real R2R task files (``R2R_<split>.json``)."""
    texts = []
    for p in paths:
        data = fileio.read_json(p, "R2R task file")
        if not isinstance(data, list) or not all(isinstance(e, dict) and isinstance(e.get("instructions"), list)
                                                 for e in data):
            raise ValueError(f"{p}: not an R2R task file (expected a list of objects with 'instructions')")
        texts += [t for e in data for t in e["instructions"] if isinstance(t, str)]
    if not texts:
        raise ValueError(f"{', '.join(map(str, paths))}: no instructions")
    return r2r_counts(texts)


def report_markdown(ds, cfg: speaker.SpeakerConfig, stats: dict, map_line: str, examples: list[int],
                    comparison: dict | None = None) -> str:
    lines = [
        f"# Instructions of `{ds.config.name}`",
        "",
        f"Speaker: `{cfg}`",
        "",
    ]
    if comparison:
        lines += ["## Train instructions as R2R counts them", "",
                  "Lower-cased alphabetic tokens; landmark mentions = object, room and door phrases of the v2 lexicon "
                  "(`speaker.reading`; on real R2R text it misses objects the lexicon lacks). Generation time in CPU "
                  "seconds of one process.", ""]
        lines += comparison_markdown(comparison) + [""]
    lines += [
        f"Generated {stats['paths']} paths x {cfg.num_instructions} instructions in {stats['generate_s']:.1f} s "
        f"({stats['paths'] / max(stats['generate_s'], 1e-9):.0f} paths/s, CPU time of one process).",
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
    ap.add_argument("--speaker", choices=speaker.VERSIONS, default=None, help="speaker version (default: the config's)")
    ap.add_argument("--r2r", nargs="+", default=(), metavar="FILE",
                    help="real R2R task files (R2R_<split>.json) to count the same way, for a column beside R2R train's")
    ap.add_argument("--no-compare", action="store_true", help="skip the other speaker's column (faster)")
    args = ap.parse_args(argv)
    fields = {f.name for f in dataclasses.fields(dataset.DatasetConfig)}
    extras = {k: False for k in ("with_features", "with_language") if k in fields}  # not needed here
    ds = dataset.build(dataset.get_config(args.config, **extras), progress=True)
    cfg = dataclasses.replace(ds.config.speaker, seed=args.seed, difficulty=args.difficulty,
                              **({"version": args.speaker} if args.speaker else {}))
    stats = language_stats(ds, cfg)
    comparison = {f"`{args.config}` {cfg.version}": stats["r2r_counts"]}
    if not args.no_compare:
        other = other_speaker_counts(ds, cfg)
        comparison[f"`{args.config}` {'v1' if cfg.version == 'v2' else 'v2'}"] = other
    comparison["R2R train (published)"] = R2R_TRAIN
    if args.r2r:
        comparison["R2R " + ", ".join(Path(p).stem.replace("R2R_", "") for p in args.r2r)] = r2r_file_counts(args.r2r)
    stats["comparison"] = comparison
    out = Path(args.out or Path("runs") / "dataset_report" / args.config)
    ep = ds.splits["train"]
    examples = np.linspace(0, ep.size - 1, 3).astype(int).tolist()
    map_line = "_Map skipped (--no-map)._" if args.no_map else save_map(ds, ep, examples[0], out / "map.png")
    md = report_markdown(ds, cfg, stats, map_line, examples, comparison)
    fileio.write_json(out / "stats.json", {k: v for k, v in comparison.items()}, "report statistics")
    print(md)
    fileio.write_text(out / "report.md", md, "report")
    stats["vocab"].save(out / "vocab.json")
    print(f"\nwrote {out / 'report.md'}" + (f" and {out / 'map.png'}" if (out / "map.png").exists() else ""))
    return stats


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
