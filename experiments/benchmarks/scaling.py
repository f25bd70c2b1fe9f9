"""Data-parallel scaling of the train step: agent-steps/s at 1, 2, 4, 8 devices with a fixed per-device batch.

    python -m experiments.bench scaling                  # wired through experiments.bench
    python -m experiments.benchmarks.scaling [--per-device-batch 16] [--devices 1 2 4]
    XLA_FLAGS=--xla_force_host_platform_device_count=4 python -m experiments.benchmarks.scaling   # fake CPU devices

``run(device_label)`` trains, with teacher forcing, the follower's tiny model on the ``tiny`` dataset with random
8-dim features on CPU, and on accelerators the Self-Monitoring agent at the reference sizes (hidden 512) on the
``r2r`` dataset (14k training rows, enough for 8 x 1,024) with random 512-dim features, 1,024 episodes per device
on meshes of the first n devices (``parallel.make_mesh(n)``), global batch = n x per-device batch, and times the
jitted step. agent-steps/s = global batch x max_steps / seconds per iteration (the rollout length is fixed, so
this counts every scanned agent step, finished episodes included). ``ratio_to_reference``: the rate over the
1-device rate (ideal: n). Forced CPU devices share the host's cores, so CPU rows show overhead, not speed-up.
"""

from __future__ import annotations

import sys

import jax

from experiments.benchmarks import lib as benchlib
from vlnjax import cli
from vlnjax.train import configs, parallel
from vlnjax.train import data as data_lib
from vlnjax.train import train as T


def _setup(gpu: bool):
    if gpu:
        cfg = configs.get_config("smna", ["dataset=r2r", "forcing=teacher", "eval_every=0"])
        dim, name = 512, "r2r"
    else:
        cfg = configs.get_config("follower_tiny", ["forcing=teacher", "eval_every=0"])
        dim, name = 8, "tiny"
    ds = data_lib.build_dataset(name, features="none")
    return cfg, data_lib.from_synthetic(ds, features=data_lib.random_features(ds.houses, dim, seed=1))


def run(device_label: str, per_device_batch: int | None = None, device_counts=(1, 2, 4, 8), repeats: int = 5,
        gpu: bool | None = None) -> list[dict]:
    gpu = jax.devices()[0].platform != "cpu" if gpu is None else gpu
    per_device_batch = per_device_batch or (1024 if gpu else 16)
    base, data = _setup(gpu)
    rows_available = data.split(base.train_split).size
    counts = [n for n in device_counts if n <= jax.device_count()]
    rows, ref = [], None
    for n in counts:
        b = n * per_device_batch
        if b > rows_available:
            print(f"scaling: skipping {n} devices: global batch {b} > {rows_available} training rows")
            continue
        cfg = configs.apply_overrides(base, [f"batch_size={b}", f"num_devices={n}"])
        mesh = parallel.make_mesh(n)
        fns, agent_cfg = T.make_agent(cfg, data)
        tables = parallel.put_replicated(data.world(), mesh)
        arrays = parallel.put_replicated(data.arrays(cfg.train_split), mesh)
        step = T.make_train_step(cfg, data, fns, agent_cfg, mesh=mesh)
        box = [T.init_train_state(cfg, data, fns, tables, arrays, agent_cfg, mesh=mesh)]

        def one():  # the state is donated: keep the latest in the box
            box[0], m = step(box[0], tables, arrays)
            return m["loss"]

        sec = benchlib.time_fn(one, repeats=repeats, min_time=2.0)
        rate = b * cfg.max_steps / sec
        ref = rate if ref is None else ref
        rows.append(benchlib.row(f"train.scaling.{cfg.model}.{n}dev", device_label, b, rate, "agent-steps/s",
                                 rate / ref, devices=n, per_device_batch=per_device_batch,
                                 notes=f"{n} device(s) x batch {per_device_batch}, T={cfg.max_steps}, "
                                       f"{cfg.name}, teacher forcing; ratio = rate / 1-device rate"))
        print(f"scaling {n} device(s) B={b:>5d}  {rate:10.1f} agent-steps/s  ({sec * 1e3:.1f} ms / iteration)")
    return rows


def main(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.benchmarks.scaling", description=__doc__.split("\n\n")[0])
    p.add_argument("--per-device-batch", type=cli.positive_int, default=None)
    p.add_argument("--devices", type=cli.positive_int, nargs="*", default=[1, 2, 4, 8])
    p.add_argument("--repeats", type=cli.positive_int, default=5)
    args = p.parse_args(argv)
    for r in run(benchlib.device_label(), args.per_device_batch, args.devices, args.repeats):
        print(f"{r['name']:32s} B={r['batch']:>6d} {r['value']:.4g} {r['unit']}  x{r['ratio_to_reference']:.2f}")


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
