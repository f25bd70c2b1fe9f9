"""Write a synthetic benchmark in the real R2R formats, so every tool written for R2R runs on it.

    python -m experiments.export_r2r --config small --out exports/small

Produces ``connectivity/{scan}_connectivity.json`` per house, ``R2R_{split}.json`` with the template
instructions (three per path), ``features.tsv`` (base64 float32 [36, F] per viewpoint, when the
dataset has view features) and ``scans.txt`` listing which scans belong to which split.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vlnjax import cli, fileio
from vlnjax.env import r2r
from vlnjax.env.world import dataset


def export(ds: dataset.Dataset, out: Path, with_features: bool = True) -> dict:
    out = Path(out)
    if ds.instructions is None:
        raise ValueError(f"dataset {ds.config.name!r} has no instructions (built with with_language=False)")
    names = [f"{ds.config.name}_{split}_{h:04d}" for h, split in enumerate(ds.house_split)]
    scans = r2r.export_connectivity(ds.houses, out / "connectivity", names)
    files = {}
    for split in dataset.SPLITS:
        f = out / f"R2R_{split}.json"
        r2r.write_tasks(f, ds.split(split), scans, ds.instructions[split])
        files[split] = f
    if with_features and ds.features is not None:
        files["features"] = out / "features.tsv"
        r2r.write_features_tsv(files["features"], ds.features.astype("float32"), scans)
    fileio.write_text(out / "scans.txt", "".join(f"{n}\t{s}\n" for n, s in zip(names, ds.house_split)),
                      "scan list")
    return {"scans": scans, "files": files}


def main(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.export_r2r", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="small", choices=sorted(dataset.CONFIGS))
    p.add_argument("--out", required=True, type=cli.output_dir)
    p.add_argument("--no-features", action="store_true", help="skip the feature TSV")
    args = p.parse_args(argv)
    ds = dataset.build(args.config, progress=True)
    res = export(ds, Path(args.out), with_features=not args.no_features)
    for k, f in res["files"].items():
        print(f"{k:12s} {f}")
    print(f"{len(res['scans'].scans)} scans in {Path(args.out) / 'connectivity'}")


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
