"""Benchmarks: ``python -m experiments.bench {env,render,train,robot,scaling,all} [--sizes ...] [--no-record]``.

Each suite measures the jitted code at several batch sizes and a plain NumPy/Python reference of the
same thing in the same run; rows go to docs/benchmarks.json and docs/benchmarks.md. ``scaling``
(``experiments.benchmarks.scaling``) is the data-parallel train step at 1, 2, 4, 8 devices with a fixed per-device batch
(``--sizes``: that batch); it is not part of ``all``. ``robot`` (``experiments.benchmarks.robot``): MJX robot physics
per wall layout vs ``mujoco.rollout`` and ``RobotEnv`` env-steps (``--config``: the houses, default small; ``--impl``
jax or warp).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from experiments.benchmarks import lib as benchlib
from experiments.benchmarks import render as bench_render
from experiments.benchmarks import robot as bench_robot
from experiments.benchmarks import scaling as bench_scaling
from experiments.benchmarks import train as bench_train
from tests.reference.numpy_env import NumpyNavEnv
from vlnjax import cli, fileio
from vlnjax.env import api
from vlnjax.env import constants as C
from vlnjax.env import rollout as rollout_lib
from vlnjax.env.api import CANDIDATE_FIELDS
from vlnjax.env.graph_nav import GraphNavEnv, observations
from vlnjax.env.rollout import RolloutConfig
from vlnjax.env.world import dataset
from vlnjax.train import configs

# ----------------------------------------------------------------------------- env


@dataclasses.dataclass(frozen=True)
class _RandomWalk:
    """A policy that never stops, so every one of B x T steps is a real transition.

    ``scored=False``: a uniform valid neighbour; ``scored=True``: the candidate features (``obs.cand_feat``) scored by
    a fixed linear head (``params``) plus Gumbel noise, so the gather cannot be elided."""

    scored: bool = False
    privileged = False

    def init(self, params, key, instruction, obs):
        return None, ()

    def act(self, w, context, carry, obs, key):
        mask = obs.cand_mask if self.scored else obs.action_mask[:, :-1]
        k = mask.shape[-1]
        if not self.scored:
            # counter-based bits are far cheaper than categorical sampling at 1e9 draws/s
            u = jax.random.randint(key, obs.node.shape, 0, 1 << 30)
            a = u % jnp.maximum(mask.sum(-1), 1)  # neighbours are packed first in the padded slots
        else:
            logits = jnp.einsum("bkf,f->bk", obs.cand_feat, w, preferred_element_type=jnp.float32)
            g = jax.random.gumbel(key, logits.shape)
            a = jnp.argmax(jnp.where(mask, logits + g, -jnp.inf), -1)
        return jnp.minimum(a, k - 1).astype(jnp.int32), carry, {}

    def commit(self, w, context, carry, obs, action):
        return carry


def _episode_batch(ep, batch, key):
    idx = jax.random.randint(key, (batch,), 0, ep.size)
    return jax.tree.map(lambda x: x[idx], ep)


def copy_bandwidth(nbytes: int = 1 << 30, repeats: int = 5) -> float:
    """Bytes/s the device moves in a plain copy of an ``nbytes`` buffer (read + write counted), the practical ceiling
    that the gather rows are compared with."""
    x = jnp.zeros((nbytes // 4,), jnp.float32)
    f = jax.jit(lambda a: a + 1.0)
    return 2 * nbytes / benchlib.time_fn(f, x, repeats=repeats)


def bench_env(sizes, steps=15, feat_dim=512, repeats=5, numpy_batch=256, config="r2r", max_obs_batch=1 << 20,
              rows=None):
    # graphs and episodes only: the observation table below is random, instructions are not used
    ds = dataset.build(dataset.get_config(config, with_language=False, with_features=False), progress=True)
    houses = jax.tree.map(jnp.asarray, ds.houses)
    ep = jax.tree.map(jnp.asarray, ds.split("train"))
    dev = benchlib.device_label()
    # A random table of the right shape (no scene content): this benchmark measures gather cost only.
    # bf16 on accelerators (half the bytes); CPUs have no fast bf16 path, so float32 there.
    dtype = jnp.float32 if jax.devices()[0].platform == "cpu" else jnp.bfloat16
    h, v = houses.vp_mask.shape
    table = jax.random.normal(jax.random.PRNGKey(0), (h, v, C.NUM_VIEWS, feat_dim), dtype)
    w = jax.random.normal(jax.random.PRNGKey(1), (feat_dim,), dtype)
    itemsize = jnp.dtype(dtype).itemsize
    k_nbrs = houses.max_neighbours
    rows = benchlib.RowLog() if rows is None else rows
    peak = copy_bandwidth(1 << 30 if dtype == jnp.bfloat16 else 1 << 26)
    rows.add(benchlib.row("device.copy_bandwidth", dev, None, peak, "bytes/s",
                          notes="x + 1 over a 1 GiB (GPU) / 64 MiB (CPU) float32 buffer, read + write counted"))

    # NumPy reference: the same environment, one episode at a time, with the same policies.
    ref = NumpyNavEnv(ds.houses, np.asarray(table.astype(jnp.float32)), max_steps=steps)
    rng = np.random.default_rng(0)
    npe = ds.split("train")
    ref_rate = {}
    for mode in ("none", "candidates"):
        n = numpy_batch if mode == "none" else numpy_batch // 4
        w_np = np.asarray(w.astype(jnp.float32))
        t0 = time.perf_counter()
        for i in range(n):
            j = i % npe.size
            s = ref.reset(int(npe.house[j]), int(npe.start[j]), int(npe.goal[j]), float(npe.heading[j]))
            while not s["done"]:
                valid = ref.valid_actions(s)
                if mode == "none":
                    a = valid[int(rng.integers(len(valid)))]
                else:
                    f, _ = ref.candidates(s)
                    sc = f[valid] @ w_np + rng.gumbel(size=len(valid))
                    a = valid[int(np.argmax(sc))]
                s = ref.step(s, a)
        ref_rate[mode] = n * steps / (time.perf_counter() - t0)
        rows.add(benchlib.row(f"env.numpy_reference.{mode}", dev, n, ref_rate[mode], "env-steps/s",
                              notes=f"plain Python loop, T={steps}"))

    no_tokens = api.Instruction(tokens=jnp.zeros((1, 1), jnp.int32))
    # "candidates": the view gather features[house, node, view(slot)] per neighbour slot; "candidate_table": the
    # candidate-major [H, V, K, F] table that training uses (one contiguous K x F row per agent and step)
    cand_table = jax.jit(observations.candidate_table)(houses, table)
    for mode in ("none", "candidates", "candidate_table"):
        policy = _RandomWalk(scored=mode != "none")
        env = GraphNavEnv(max_steps=steps, observe=CANDIDATE_FIELDS if mode != "none" else ())
        world = api.World(houses=houses, features=table, room_label=jnp.zeros(houses.vp_mask.shape, jnp.int32),
                          cand_features=cand_table if mode == "candidate_table" else None)

        @jax.jit
        def run(key, batch_ep):
            ro = rollout_lib.rollout(env, world, policy, w, batch_ep, no_tokens, key, RolloutConfig(labels=False))
            return ro.traj[:, -1].sum() + ro.final.t.sum()  # scalar: no big device->host copy

        for b in sizes:
            if mode != "none" and b > max_obs_batch:
                continue  # the [B, K, F] observation alone would not fit in device memory
            batch_ep = _episode_batch(ep, b, jax.random.PRNGKey(b))
            sec = benchlib.time_fn(run, jax.random.PRNGKey(7), batch_ep, repeats=repeats)
            rate = b * steps / sec
            extra = {}
            notes = f"T={steps}, random walk (no STOP), {config} houses"
            if mode != "none":
                per_step = k_nbrs * feat_dim * itemsize
                extra["bytes_gathered_per_s"] = b * steps * per_step / sec
                extra["share_of_copy_bandwidth"] = extra["bytes_gathered_per_s"] / peak
                notes += (f", K={k_nbrs} x F={feat_dim} {jnp.dtype(dtype).name} ({per_step} B/step), "
                          + ("view gather" if mode == "candidates" else "candidate-major table"))
            name = {"none": "env.transitions_no_obs", "candidates": "env.steps_candidate_obs",
                    "candidate_table": "env.steps_candidate_table"}[mode]
            ref = ref_rate["none" if mode == "none" else "candidates"]
            rows.add(benchlib.row(name, dev, b, rate, "env-steps/s", rate / ref, notes=notes, **extra))
            print(f"{name:28s} B={b:>8d}  {rate / 1e6:10.2f} M steps/s  ({sec * 1e3:.2f} ms / rollout)"
                  + (f"  {extra['bytes_gathered_per_s'] / 1e12:.2f} TB/s gathered "
                     f"({100 * extra['share_of_copy_bandwidth']:.0f}% of the copy bandwidth)" if extra else ""))
    return rows


def profile_rows(rows: list[dict], device: str, source) -> list[dict]:
    """``experiments.profile_train`` rows -> benchmark rows ``train.<config>@<tag>.agent_steps`` (agent-steps/s over
    all packed seeds) and ``.ms_per_iteration``."""
    out = []
    for i, r in enumerate(rows):
        missing = {"tag", "config", "batch", "seeds", "ms_per_iteration", "agent_steps_per_s"} - set(r)
        if missing:
            raise ValueError(f"{source}: row {i + 1} is not a profile_train row (missing {sorted(missing)})")
        tokens = f", {r['tokens']} token columns" if "tokens" in r else ""
        notes = (f"experiments.profile_train, hidden {r.get('hidden', '?')}, T=15, small, {r['seeds']} seed(s) "
                 f"packed, batch {r['batch']} per seed{tokens}, set {' '.join(r.get('set') or []) or '-'}, "
                 f"compile {r.get('compile_s', 0):.1f} s")
        name = f"train.{r['config']}@{r['tag']}"
        out.append(benchlib.row(f"{name}.agent_steps", device, r["batch"], r["agent_steps_per_s"], "agent-steps/s",
                                notes=notes, seeds=r["seeds"], ms_per_iteration=r["ms_per_iteration"]))
        out.append(benchlib.row(f"{name}.ms_per_iteration", device, r["batch"], r["ms_per_iteration"], "ms/iteration",
                                notes=notes, seeds=r["seeds"]))
    return out


def main(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.bench", description=__doc__)
    p.add_argument("suite", choices=["env", "render", "train", "robot", "scaling", "all", "merge"])
    p.add_argument("files", nargs="*", help="for merge: benchmark JSON files (e.g. from a GPU run) to add; for "
                   "train: key=value config overrides for every model (e.g. scan_unroll=3; the rows' names carry them)")
    p.add_argument("--json-out", default=None, type=cli.output_file,
                   help="also write this run's rows to this JSON file")
    p.add_argument("--sizes", type=cli.positive_int, nargs="*", default=None, help="batch sizes")
    p.add_argument("--repeats", type=cli.positive_int, default=5)
    p.add_argument("--no-record", action="store_true", help="print only; do not touch docs/")
    p.add_argument("--config", default=None, help="dataset config for the env suite (r2r) / robot suite (small)")
    p.add_argument("--impl", default="jax", choices=["jax", "warp"], help="robot suite: the MJX implementation")
    p.add_argument("--env-sizes", type=cli.positive_int, nargs="*", default=None,
                   help="robot suite: env batch sizes (given with no value: no env rows)")
    p.add_argument("--layouts", nargs="+", default=None, choices=list(bench_robot.M.LAYOUTS),
                   help="robot suite: the wall layouts to time (default: all)")
    p.add_argument("--models", default=None,
                   help="for train: comma-separated model configs (default: every one in bench_train.MODELS)")
    p.add_argument("--set", nargs="*", default=[], help=argparse.SUPPRESS)  # deprecated spelling
    p.add_argument("--device", default=None, help="for merge of profile_train .jsonl rows: the device they ran on")
    args = p.parse_args(argv)
    gpu = jax.devices()[0].platform != "cpu"
    rows = benchlib.RowLog(args.json_out)  # rewritten after every row of the env and robot suites
    if args.suite == "merge":
        for f in args.files:
            if str(f).endswith(".jsonl"):  # experiments.profile_train --json-out rows
                if not args.device:
                    p.error(f"{f}: profile_train rows name no device; give --device (e.g. 'NVIDIA H200')")
                rows += profile_rows(fileio.read_jsonl(f, "profile_train JSONL"), args.device, f)
                continue
            got = fileio.read_json(f, "benchmark JSON file")
            if not isinstance(got, list) or not all(isinstance(r, dict) and {"name", "device", "batch"} <= set(r)
                                                    for r in got):
                raise ValueError(f"{f}: expected a JSON list of benchmark rows (objects with name, device, batch)")
            rows += got
        benchlib.record(rows)
        print(f"merged {len(rows)} rows into docs/benchmarks.json")
        return rows
    if args.suite in ("env", "all"):
        sizes = args.sizes or ([1024, 16384, 65536, 262144, 1048576, 4194304, 16777216] if gpu else [256, 4096, 65536])
        bench_env(sizes, repeats=args.repeats, config=args.config or "r2r", rows=rows)
    if args.suite in ("render", "all"):

        sizes = args.sizes or ([256, 4096, 65536, 262144] if gpu else [16, 256, 1024])
        rows += bench_render.run(sizes, benchlib.device_label())
    if args.suite in ("train", "all"):

        def sink(train_rows, done=list(rows)):
            if args.json_out:
                fileio.write_json(args.json_out, done + train_rows, "benchmark JSON", indent=1)

        models = tuple(args.models.split(",")) if args.models else bench_train.MODELS
        unknown = sorted(set(models) - set(bench_train.MODELS))
        if unknown:
            p.error(f"--models: unknown {unknown}; choose from {', '.join(bench_train.MODELS)}")
        rows += bench_train.run(benchlib.device_label(), gpu=gpu, models=models, batches=args.sizes,
                                repeats=args.repeats, sink=sink,
                                overrides=configs.cli_overrides([f for f in args.files if "=" in f], args.set))
    if args.suite == "robot":
        sizes = args.sizes or ([1024, 16384, 131072] if gpu else [16, 64, 256])
        env_sizes = ([256, 4096] if gpu else [8, 32]) if args.env_sizes is None else args.env_sizes
        bench_robot.run(sizes, benchlib.device_label(), config=args.config or "small", env_sizes=env_sizes,
                        repeats=args.repeats, impl=args.impl, layouts=tuple(args.layouts or bench_robot.M.LAYOUTS),
                        rows=rows)
    if args.suite == "scaling":

        rows += bench_scaling.run(benchlib.device_label(), per_device_batch=(args.sizes or [None])[0],
                                  repeats=args.repeats)
    if args.json_out:
        fileio.write_json(args.json_out, rows, "benchmark JSON", indent=1)
    if not args.no_record:
        benchlib.record(rows)
    for r in rows:
        ratio = r.get("ratio_to_reference")
        print(f"{r['name']:32s} {r['device']:24s} B={r['batch']!s:>8s} {r['value']:.4g} {r['unit']}"
              + (f"  ({ratio:.0f}x reference)" if ratio else ""))
    return rows


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
