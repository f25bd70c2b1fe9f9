"""Renderer throughput: jitted raycaster vs the plain NumPy reference on the same scenes.

    python -m experiments.bench render            # wired through experiments.bench
    python -m experiments.benchmarks.render [--sizes 16 256] [--res 32]

``run(sizes, device_label)`` renders batches of 32x32 RGB-D-semantic views (random continuous poses
at the viewpoints of 8 generated houses: R2R panorama elevations, random headings) with
``render.render_batch`` under jit, and a few of the same views with ``render_ref.render_reference``.
Rows: views/s and rays/s (pixels/s) per batch size, each with its ratio to the NumPy reference.
"""

from __future__ import annotations

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from experiments.benchmarks import lib as benchlib
from tests.reference import render_ref
from vlnjax import cli
from vlnjax.env.perception import render as R
from vlnjax.env.world import house as house_lib

NUM_HOUSES = 8


def scene(n_houses: int = NUM_HOUSES, seed: int = 0):
    """A stack of generated houses (host NumPy leaves) for benchmarks."""
    return house_lib.pad_houses([house_lib.generate_house((seed, 9, i)) for i in range(n_houses)])


def poses(houses, n: int, seed: int = 0):
    """n random poses at viewpoints: (house index [n], pose [n, 5]); R2R elevations, random headings."""
    rng = np.random.default_rng(seed)
    hv = np.argwhere(np.asarray(houses.vp_mask))
    pick = hv[rng.integers(len(hv), size=n)]
    xyz = np.asarray(houses.vp_pos)[pick[:, 0], pick[:, 1]]
    head = rng.uniform(0, 2 * np.pi, n)
    elev = np.radians(rng.choice([-30.0, 0.0, 30.0], n))
    return pick[:, 0].astype(np.int32), np.concatenate([xyz, head[:, None], elev[:, None]], 1).astype(np.float32)


def reference_views_per_s(houses, cfg: R.RenderConfig, n: int = 3, seed: int = 1) -> float:
    idx, ps = poses(houses, n, seed)
    t0 = time.perf_counter()
    for i, p in zip(idx, ps):
        render_ref.render_reference(jax.tree_util.tree_map(lambda x: x[i], houses), p, cfg)
    return n / (time.perf_counter() - t0)


def run(sizes, device_label: str, res: int = 32, repeats: int = 5, max_chunk: int = 1 << 16,
        compare_methods: bool = True) -> list[dict]:
    """Rows for each batch size in ``sizes``: views/s and rays/s at ``res`` x ``res`` with the default
    ``RenderConfig`` (method "auto"), plus, if ``compare_methods``, views/s of the explicit "cells" and
    "brute" methods at the largest batch not above ``max_chunk`` (rows ``render_views_RxR_<method>``).

    Batches above ``max_chunk`` views run as a ``lax.map`` over chunks inside one jitted call (bounded
    memory; the timing still covers the whole batch)."""
    cfg = R.RenderConfig(height=res, width=res)
    houses = scene()
    s = jax.device_put(R.scene_of(houses))
    ref = reference_views_per_s(houses, cfg)
    rows = [benchlib.row(f"render_numpy_reference_{res}x{res}", device_label, 1, ref, "views/s", 1.0,
                         note="render_ref.render_reference, one view at a time")]

    def make(cfg):
        @jax.jit
        def fn(idx, ps):
            n = idx.shape[0]
            if n <= max_chunk:
                v = R.render_batch(s, idx, ps, cfg)
                return v.rgb, v.depth, v.kind, v.room, v.obj
            c = n // max_chunk
            v = jax.lax.map(lambda a: R.render_batch(s, a[0], a[1], cfg), (idx.reshape(c, -1), ps.reshape(c, -1, 5)))
            return v.rgb, v.depth, v.kind, v.room, v.obj

        return fn

    fn = make(cfg)
    for b in sizes:
        if b > max_chunk and b % max_chunk:
            raise ValueError(f"batch {b} above max_chunk={max_chunk} must be a multiple of it")
        idx, ps = poses(houses, b, seed=2)
        idx, ps = jax.device_put(jnp.asarray(idx)), jax.device_put(jnp.asarray(ps))
        t = benchlib.time_fn(fn, idx, ps, repeats=repeats, min_time=2.0)
        vps = b / t
        rows.append(benchlib.row(f"render_views_{res}x{res}", device_label, b, vps, "views/s", vps / ref))
        rows.append(benchlib.row(f"render_rays_{res}x{res}", device_label, b, vps * res * res, "rays/s", vps / ref))
    fitting = [b for b in sizes if b <= max_chunk]
    if compare_methods and fitting:
        b = max(fitting)
        idx, ps = poses(houses, b, seed=2)
        idx, ps = jax.device_put(jnp.asarray(idx)), jax.device_put(jnp.asarray(ps))
        for method in ("cells", "brute"):
            t = benchlib.time_fn(make(R.RenderConfig(height=res, width=res, method=method)), idx, ps, repeats=repeats, min_time=2.0)
            rows.append(benchlib.row(f"render_views_{res}x{res}_{method}", device_label, b, b / t, "views/s", b / t / ref))
    return rows


def main(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.benchmarks.render", description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=cli.positive_int, nargs="*", default=None)
    p.add_argument("--res", type=cli.positive_int, default=32)
    args = p.parse_args(argv)
    gpu = jax.devices()[0].platform != "cpu"
    sizes = args.sizes or ([256, 4096, 65536, 262144] if gpu else [16, 256, 1024])
    for r in run(sizes, benchlib.device_label(), res=args.res):
        print(f"{r['name']:32s} B={r['batch']:>8d} {r['value']:.4g} {r['unit']}  ratio {r['ratio_to_reference']:.3g}")


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
