"""Data parallelism over all visible devices with JAX's SPMD machinery (``Mesh`` + ``NamedSharding``).

The train step (``train.make_train_step``) is one ``jax.jit`` over a 2-D device mesh with axes ("seed", "data"):

* the per-iteration episode batch (rows drawn by ``train.batch_indices``, a pure function of (seed, iteration))
  is constrained to be sharded along "data" (``jax.lax.with_sharding_constraint`` inside the vmapped update);
* parameters, optimizer state and the other per-seed state (leading seed axis [S]) are replicated over "data"
  and sharded over "seed" when the number of seeds divides the seed axis (``cfg.mesh_seed_axis``; default 1,
  i.e. no seed sharding). If it does not, the state is replicated and the batch is sharded over both axes;
* the feature tables and the train split's rows are replicated.

The compiler (GSPMD) partitions the rollout and the loss over the batch shards and inserts the all-reduce of the
gradients (the loss is a mean over the global batch); there is no hand-written collective. The global batch, its
order and every random draw are the same for any device count (the batch is drawn before it is sharded, and JAX's
partitionable threefry makes random values independent of the sharding), so a run on N devices equals the
1-device run up to float summation order. One device is the same code path (a 1x1 mesh).

Configuration (``TrainConfig``): ``num_devices`` (0 = all of ``jax.devices()``) and ``mesh_seed_axis``. The
batch size must divide by the size of the axes the batch is sharded over. Both fields may change on resume.

Multi-host (e.g. 2 hosts x 8 GPUs): start the same program on every host and call, before any other JAX call,

    jax.distributed.initialize()   # on SLURM / Cloud TPU auto-detected; else:
    # jax.distributed.initialize(coordinator_address="host0:1234", num_processes=2, process_id=<0 or 1>)

after which ``jax.devices()`` lists the devices of all hosts and ``make_mesh()`` spans them (the data axis runs
over hosts). Every host builds the same data and draws the same global batch (pure in (seed, iteration)), so no
input pipeline needs to be split by host; each device computes only its shard. Checkpoints (Orbax) are written
collectively. Only single-host runs are tested here (on CPU with
``XLA_FLAGS=--xla_force_host_platform_device_count=4``). Untested multi-host caveat: the host loop reads metrics
and flags with ``jax.device_get``, which needs them fully replicated, so keep ``mesh_seed_axis=1`` there (seeds
sharded over hosts would need ``jax.experimental.multihost_utils.process_allgather``).
"""

from __future__ import annotations

from typing import Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from vlnjax.train.configs import ConfigError

SEED, DATA = "seed", "data"


class MeshError(ConfigError):
    """A mesh that does not fit the devices, the seeds or the batch; the message names the values."""


def make_mesh(num_devices: int | None = None, seed_axis: int = 1, devices: Sequence | None = None) -> Mesh:
    """A ("seed", "data") mesh of the first ``num_devices`` of ``devices`` (default ``jax.devices()``; None or 0:
    all of them) with ``seed_axis`` devices along "seed" and the rest along "data"."""
    devs = list(jax.devices() if devices is None else devices)
    if num_devices:
        if num_devices > len(devs):
            raise MeshError(f"num_devices={num_devices} but only {len(devs)} devices are visible ({devs[0].platform})")
        devs = devs[:num_devices]
    n = len(devs)
    if not isinstance(seed_axis, int) or seed_axis < 1 or n % seed_axis:
        raise MeshError(f"mesh_seed_axis={seed_axis} must be a positive divisor of the {n} devices of the mesh")
    return Mesh(np.asarray(devs, dtype=object).reshape(seed_axis, n // seed_axis), (SEED, DATA))


def mesh_for(cfg, mesh: Mesh | None = None) -> Mesh:
    """``mesh`` if given, else the mesh of ``cfg.num_devices`` / ``cfg.mesh_seed_axis``."""
    return mesh if mesh is not None else make_mesh(cfg.num_devices or None, cfg.mesh_seed_axis)


def seed_spec(mesh: Mesh, num_seeds: int):
    """The mesh axis of the leading seed axis of the state: "seed" if the seeds divide it (and it is > 1)."""
    s = mesh.shape[SEED]
    return SEED if s > 1 and num_seeds % s == 0 else None


def batch_axes(mesh: Mesh, num_seeds: int):
    """Mesh axes the episode batch is sharded over: "data", or ("seed", "data") when the seeds are not sharded."""
    return DATA if seed_spec(mesh, num_seeds) is not None or mesh.shape[SEED] == 1 else (SEED, DATA)


def batch_shards(mesh: Mesh, num_seeds: int) -> int:
    axes = batch_axes(mesh, num_seeds)
    return int(np.prod([mesh.shape[a] for a in ((axes,) if isinstance(axes, str) else axes)]))


def check_batch(mesh: Mesh, num_seeds: int, batch_size: int) -> None:
    n = batch_shards(mesh, num_seeds)
    if batch_size % n:
        raise MeshError(f"batch_size={batch_size} does not divide by the {n} devices of the mesh's data axis "
                        f"(mesh {dict(mesh.shape)}); use a batch size that is a multiple of {n} or set num_devices")


def replicated(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, P())


def state_sharding(mesh: Mesh, num_seeds: int) -> NamedSharding:
    """Sharding of every leaf with a leading seed axis [S] (TrainState, metrics): sharded over "seed" if the seeds
    divide it, else replicated."""
    return NamedSharding(mesh, P(seed_spec(mesh, num_seeds)))


def batch_constraint(mesh: Mesh, num_seeds: int):
    """``shard(tree)``: constrain every leaf's leading (batch) axis to the batch axes; for use inside the update
    vmapped over seeds with ``spmd_axis_name=seed_spec(mesh, num_seeds)``."""
    sh = NamedSharding(mesh, P(batch_axes(mesh, num_seeds)))

    def shard(tree):
        return jax.tree_util.tree_map(lambda x: jax.lax.with_sharding_constraint(x, sh), tree)

    return shard


def put_replicated(tree, mesh: Mesh):
    """``tree`` (tables, split arrays) copied once onto every device of the mesh."""
    return jax.device_put(tree, replicated(mesh))
