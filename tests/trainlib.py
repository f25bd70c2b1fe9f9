"""Shared helpers of the training tests: tiny data with a small random feature table, subsets, compile cache.

Identical XLA programs (same config and shapes) recur across the training tests (e.g. a run and its resume
build fresh jitted closures), so the tests turn on JAX's persistent compilation cache in a temporary folder
(``VLNJAX_TEST_JAX_CACHE`` to choose it): each program compiles once per session.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import jax
import numpy as np

from vlnjax.train import data as data_lib

FEATURE_DIM = 8


def compile_cache_dir() -> str:
    return os.environ.get("VLNJAX_TEST_JAX_CACHE") or os.path.join(
        tempfile.gettempdir(), f"vlnjax-test-jax-cache-{os.getuid()}")


def enable_compile_cache() -> None:
    d = compile_cache_dir()
    jax.config.update("jax_compilation_cache_dir", d)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


@functools.lru_cache(maxsize=None)
def tiny_dataset():
    return data_lib.build_dataset("tiny", features="none")


@functools.lru_cache(maxsize=None)
def tiny_data() -> data_lib.NavData:
    """NavData of the ``tiny`` dataset with a random [H, V, 36, 8] feature table (independent of perception)."""
    ds = tiny_dataset()
    feats = data_lib.random_features(ds.houses, FEATURE_DIM, seed=1)
    return data_lib.from_synthetic(ds, features=feats)


def subset(data: data_lib.NavData, **rows) -> data_lib.NavData:
    """A copy whose named splits keep only their first ``rows[split]`` instructions."""
    splits = dict(data.splits)
    for name, n in rows.items():
        s = splits[name]
        take = lambda x: np.asarray(x)[:n]
        splits[name] = dataclasses.replace(
            s, episodes=jax.tree_util.tree_map(take, s.episodes), tokens=s.tokens[:n], instr_ids=s.instr_ids[:n],
            episode_index=s.episode_index[:n], goal_known=s.goal_known[:n])
    return dataclasses.replace(data, splits=splits)


def first_seed(tree):
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[0], tree)


def run_cli(module: str, *args: str, timeout: float = 300, fast_compile: bool = True) -> subprocess.CompletedProcess:
    """``python -m <module> <args>`` in a subprocess from the repository root, sharing the tests' persistent
    compilation cache. ``fast_compile``: XLA's backend optimisation off (``--xla_backend_optimization_level=0``):
    end-to-end runs of a few tiny iterations are dominated by compilation, which this cuts ~3x."""
    env = dict(os.environ)
    env["JAX_COMPILATION_CACHE_DIR"] = compile_cache_dir()
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    env["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"
    if fast_compile and "xla_backend_optimization_level" not in env.get("XLA_FLAGS", ""):
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()
    return subprocess.run([sys.executable, "-m", module, *args], cwd=Path(__file__).resolve().parents[1], env=env,
                          capture_output=True, text=True, timeout=timeout)
