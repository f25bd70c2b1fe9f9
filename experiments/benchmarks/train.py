"""Training benchmark rows: ms per iteration and agent-steps/s of one jitted train step, per model.

An iteration = rollout scan over ``max_steps`` env steps + loss + grad + Adam update (``train.make_train_step``);
agent-steps/s = batch x max_steps / seconds per iteration. Also compile time and peak device memory (where the
backend reports it). CPU runs use hidden 128 so the suite finishes in minutes; GPU runs the reference sizes.
"""

from __future__ import annotations

import time

import jax
import numpy as np

from experiments.benchmarks import lib as benchlib
from vlnjax.train import configs, train

MODELS = ("seq2seq", "follower", "smna", "smna_room_ht", "cma_panoramic")


def _program_memory(step, *args):
    """Device bytes of the compiled train step alone (arguments + outputs + temporaries, XLA's memory analysis),
    or None where the backend does not report it. Unlike the allocator's peak it does not carry over from the
    models measured before in the same process."""
    try:
        m = step.lower(*args).compile().memory_analysis()
        return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
                   - getattr(m, "alias_size_in_bytes", 0))
    except Exception:  # noqa: BLE001 -- not every backend / jax version implements it
        return None


def time_train_step(cfg, data, repeats: int = 5, warmup: int = 0, trim: bool = True) -> dict:
    """Compile time and median seconds per iteration of a config's jitted train step (after ``warmup`` extra
    iterations); also returns the program and its inputs (``state`` is the state after the timed iterations)."""
    fns, agent_cfg = train.make_agent(cfg, data)
    world = train.make_world(cfg, data, agent_cfg)
    # (the plain call when trimming, so that this file also times older vlnjax checkouts: device/speed.sh)
    arrays = data.arrays(cfg.train_split, False) if trim else data.arrays(cfg.train_split, False, trim=False)
    state = train.init_train_state(cfg, data, fns, world, arrays, agent_cfg)
    step = train.make_train_step(cfg, data, fns, agent_cfg)
    t0 = time.perf_counter()
    state, m = step(state, world, arrays)
    jax.block_until_ready(m)
    compile_s = time.perf_counter() - t0
    for _ in range(warmup):
        state, m = step(state, world, arrays)
    jax.block_until_ready(m)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        state, m = step(state, world, arrays)
        jax.block_until_ready(m)
        times.append(time.perf_counter() - t0)
    return dict(compile_s=compile_s, seconds=float(np.median(times)), state=state, step=step, world=world,
                arrays=arrays, agent_cfg=agent_cfg)


def run(device_label: str, gpu: bool, models=MODELS, batches=None, repeats: int = 5, dataset: str = "small", sink=None,
        overrides=()):
    """Rows per (model, batch); ``sink(rows)`` is called after each one so an interrupted run keeps what it measured.

    ``overrides`` (``key=value`` config overrides, e.g. ``scan_unroll=3``) apply to every model; the rows are then
    named ``train.<model>@<key=value+...>`` so they sit beside, not over, the plain rows."""
    batches = batches or ((64, 1024) if gpu else (64,))
    size = [] if gpu else ["model.hidden=128", "model.word_embed=64", "model.img_proj=128"]
    rows, data = [], None
    for name in models:
        for b in batches:
            cfg = configs.get_config(name, [f"dataset={dataset}", f"batch_size={b}", "seeds=0", *size, *overrides])
            if data is None:
                data = train.build_data(cfg)
            t = time_train_step(cfg, data, repeats)
            state, step, tables, arrays, agent_cfg = t["state"], t["step"], t["world"], t["arrays"], t["agent_cfg"]
            compile_s, sec = t["compile_s"], t["seconds"]
            steps_s = b * cfg.max_steps / sec
            hidden = agent_cfg.hidden
            notes = f"hidden {hidden}, T={cfg.max_steps}, {dataset}, compile {compile_s:.1f} s"
            peak = _program_memory(step, state, tables, arrays)
            if peak:
                notes += f", program {peak / 2**30:.2f} GiB"
            tag = name + ("@" + "+".join(overrides).replace(".", "_") if overrides else "")
            rows.append(benchlib.row(f"train.{tag}.agent_steps", device_label, b, steps_s, "agent-steps/s",
                                     notes=notes, ms_per_iteration=1e3 * sec, compile_s=compile_s, peak_bytes=peak))
            rows.append(benchlib.row(f"train.{tag}.ms_per_iteration", device_label, b, 1e3 * sec, "ms/iteration",
                                     notes=notes))
            if sink is not None:
                sink(rows)
            print(f"{tag:16s} B={b:5d} {1e3 * sec:9.1f} ms/it {steps_s / 1e3:10.1f} k agent-steps/s  compile {compile_s:.1f} s")
    return rows
