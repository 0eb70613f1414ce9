"""The scene axis over every local device: ``jax.sharding.Mesh`` + ``NamedSharding``, padded.

Batched planning has one independent problem per scene (and per validation trial), so the leading
axis is sharded over a one-axis mesh ``("scenes",)`` and ``jit`` partitions the computation (GSPMD:
the computation follows the data; no ``pmap``, no hand-written collectives). ``pad_leading`` repeats
the last row so that any count divides over the devices; callers slice the padding off again.

``optimize.solve(..., mesh=)`` shards its scenes and ``sim.run_trials(..., mesh=)`` its MJX trials
with these helpers; ``planner.plan_batch`` passes the mesh to both when ``PlannerConfig.devices``
allows more than one device. On a CPU machine,
``XLA_FLAGS=--xla_force_host_platform_device_count=4`` makes four host devices to test with.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from catgrasp_jax.errors import CatgraspInputError

__all__ = ["AXIS", "pad_leading", "scene_mesh", "shard_leading"]

AXIS = "scenes"


def scene_mesh(devices: int | list | None = None) -> Mesh:
    """A one-axis mesh over the first ``devices`` local devices (default: all of them)."""
    local = jax.local_devices()
    if isinstance(devices, int) and devices > 0:
        if devices > len(local):
            raise CatgraspInputError(f"asked for {devices} devices; this process sees {len(local)}")
        local = local[:devices]
    elif isinstance(devices, list):
        local = devices
    return Mesh(np.array(local), (AXIS,))


def pad_leading(tree: Any, multiple: int) -> tuple[Any, int]:
    """Pad every leaf's leading axis to a multiple of ``multiple`` by repeating its last row.

    Returns the padded tree and the original length.
    """
    leaves = jax.tree.leaves(tree)
    n = int(leaves[0].shape[0])
    size = -(-n // multiple) * multiple
    if size == n:
        return tree, n
    idx = np.concatenate([np.arange(n), np.full(size - n, n - 1)])
    return jax.tree.map(lambda a: a[idx], tree), n


def shard_leading(tree: Any, mesh: Mesh) -> Any:
    """Place every leaf with its leading axis split over the mesh (the rest replicated)."""
    sharding = NamedSharding(mesh, P(AXIS))
    return jax.tree.map(lambda a: jax.device_put(jnp.asarray(a), sharding), tree)
