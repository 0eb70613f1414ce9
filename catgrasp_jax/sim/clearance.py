"""Does the open hand at a pose pass through observed points? (the planner's cheap collision check).

The trial's COLLISION outcome tests the hand against the *registered models*; a candidate that is
fine on every model may still pass through the part of the real object the camera saw. This module
tests the open pre-shape against the observed cloud itself.

The open hand's geometry relative to its palm depends only on the spread, so it is computed once per
spread (``hand_shape``: C MuJoCo forward kinematics of the setup's hand with the palm at the origin)
and every pose then needs only a change of frame of the points (``points_in_hand``, NumPy-vectorised
over poses x points). Capsules are tested as segment distances, boxes in their own frame; a point
counts as inside when it lies deeper than ``margin`` [m] (sensor noise is a few millimetres).

``batch_points_in_hand`` is the same test for many (pose, cloud, spread) checks at once in one jitted
JAX program (``vmap`` over checks; clouds and check counts padded to buckets, one compiled shape for
batches of nearby sizes): the planner's candidate check on an accelerator, where the NumPy loop over
candidates cost 2-3 ms each on the host. It works in float32; a point within float32 rounding of a
primitive's surface (minus the margin) may count differently from the float64 NumPy reference.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import euler_to_matrix
from catgrasp_jax.sim.setup import TrialSetup
from catgrasp_jax.sim.trial import initial_qpos, padded_batch_size, pose_to_qpos7

__all__ = ["HandShape", "batch_points_in_hand", "hand_shape", "points_in_hand"]

#: Padding of ``batch_points_in_hand``: clouds to a multiple of this many points, checks to a power of two.
POINT_BUCKET = 1024


class HandShape(NamedTuple):
    """The open hand's collision primitives in the palm frame [m].

    Attributes:
      capsule_a, capsule_b: (C, 3) segment ends. capsule_r: (C,) radii.
      box_center: (B, 3). box_rot: (B, 3, 3) box axes (columns). box_half: (B, 3) half sizes.
    """

    capsule_a: np.ndarray
    capsule_b: np.ndarray
    capsule_r: np.ndarray
    box_center: np.ndarray
    box_rot: np.ndarray
    box_half: np.ndarray


def _shape(setup: TrialSetup, spread: float) -> HandShape:
    model = setup.model
    data = mujoco.MjData(model)
    palm7 = np.asarray(pose_to_qpos7(np.zeros(6)))
    far7 = np.array([10.0, 10.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # the object out of the way (unused)
    data.qpos[:] = np.asarray(initial_qpos(setup, palm7, far7, np.float64(spread)))
    mujoco.mj_kinematics(model, data)
    caps_a, caps_b, caps_r, box_c, box_r, box_h = [], [], [], [], [], []
    for g in setup.hand_geoms:
        pos, rot, size = data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3).copy(), model.geom_size[g]
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            half = rot[:, 2] * size[1]
            caps_a.append(pos - half)
            caps_b.append(pos + half)
            caps_r.append(size[0])
        elif model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            box_c.append(pos)
            box_r.append(rot)
            box_h.append(size[:3].copy())
        else:  # the hand is built from capsules and boxes only (``hand.barrett``)
            raise CatgraspInputError(
                f"hand geom {g} has type {model.geom_type[g]}: only capsules and boxes are handled"
            )
    return HandShape(
        np.reshape(caps_a, (-1, 3)),
        np.reshape(caps_b, (-1, 3)),
        np.asarray(caps_r, float),
        np.reshape(box_c, (-1, 3)),
        np.reshape(box_r, (-1, 3, 3)),
        np.reshape(box_h, (-1, 3)),
    )


def hand_shape(setup: TrialSetup, spread: float = 0.0) -> HandShape:
    """The open pre-shape (flexion 0, distal at its coupling offset) at ``spread`` [rad], palm frame."""
    spread = float(spread)
    return setup.compiled.get_or_build(("hand_shape", spread), lambda: _shape(setup, spread))


def points_in_hand(poses: np.ndarray, points: np.ndarray, shape: HandShape, margin: float = 0.003) -> np.ndarray:
    """How many of ``points`` (P, 3) [m, world] lie inside the open hand at each of ``poses`` (N, 6).

    Returns an int array (N,). A point is inside when it is deeper than ``margin`` [m] in any capsule
    or box of the hand.
    """
    poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    points = np.asarray(points, dtype=np.float64)
    if poses.shape[-1] != 6 or points.ndim != 2 or points.shape[-1] != 3:
        raise CatgraspInputError(f"poses must be (N, 6) and points (P, 3); got {poses.shape} and {points.shape}")
    rot = euler_to_matrix(poses[:, 3:], np)  # (N, 3, 3) palm -> world, R = Rz Ry Rx
    # Points in each palm frame: (N, P, 3).
    local = np.einsum("nji,npj->npi", rot, points[None, :, :] - poses[:, None, :3])
    inside = np.zeros(local.shape[:2], dtype=bool)
    if len(shape.capsule_r):
        a, b = shape.capsule_a, shape.capsule_b  # (C, 3)
        ab = b - a
        t = np.einsum("npck,ck->npc", local[:, :, None, :] - a, ab) / np.maximum(np.sum(ab * ab, -1), 1e-12)
        closest = a + np.clip(t, 0.0, 1.0)[..., None] * ab  # (N, P, C, 3)
        dist = np.linalg.norm(local[:, :, None, :] - closest, axis=-1)
        inside |= np.any(dist < shape.capsule_r - margin, axis=-1)
    if len(shape.box_half):
        rel = np.einsum("bki,npbk->npbi", shape.box_rot, local[:, :, None, :] - shape.box_center)
        inside |= np.any(np.all(np.abs(rel) < shape.box_half - margin, axis=-1), axis=-1)
    return inside.sum(axis=-1)


def _count_one(pose, points, valid, shape: HandShape, margin):
    """Points (Q, 3) with ``valid`` (Q,) inside the open hand ``shape`` at ``pose`` (6,): one check."""
    rot = euler_to_matrix(pose[3:], jnp)
    local = (points - pose[:3]) @ rot  # rot^T (p - t), row-wise: the palm frame
    ab = shape.capsule_b - shape.capsule_a  # (C, 3)
    rel = local[:, None, :] - shape.capsule_a  # (Q, C, 3)
    t = jnp.clip(jnp.sum(rel * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    dist = jnp.linalg.norm(rel - t[..., None] * ab, axis=-1)
    inside = jnp.any(dist < shape.capsule_r - margin, axis=-1)
    in_box = jnp.einsum("bki,qbk->qbi", shape.box_rot, local[:, None, :] - shape.box_center)
    inside |= jnp.any(jnp.all(jnp.abs(in_box) < shape.box_half - margin, axis=-1), axis=-1)
    return jnp.sum(inside & valid)


@jax.jit
def _count_batch(poses, cloud_index, clouds, valid, shapes: HandShape, margin):
    def one(pose, k, shape):
        return _count_one(pose, clouds[k], valid[k], shape, margin)

    return jax.vmap(one)(poses, cloud_index, shapes)


def batch_points_in_hand(
    poses: np.ndarray,
    cloud_index: np.ndarray,
    clouds: list[np.ndarray],
    shapes: list[HandShape],
    margin: float = 0.003,
) -> np.ndarray:
    """``points_in_hand`` for N checks at once: check n counts the points of ``clouds[cloud_index[n]]``
    inside the open hand ``shapes[n]`` at ``poses[n]`` (6,) [m, rad]. Returns an int array (N,).

    Every shape must have the same primitives (one hand at different spreads)."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 6)
    cloud_index = np.asarray(cloud_index, dtype=np.int32).reshape(-1)
    n = len(poses)
    if len(cloud_index) != n or len(shapes) != n:
        raise CatgraspInputError(f"{n} poses, {len(cloud_index)} cloud indices and {len(shapes)} shapes: need one each")
    if n == 0:
        return np.zeros(0, dtype=int)
    size = -(-max(len(c) for c in clouds) // POINT_BUCKET) * POINT_BUCKET
    padded = np.zeros((len(clouds), size, 3), dtype=np.float32)
    valid = np.zeros((len(clouds), size), dtype=bool)
    for k, c in enumerate(clouds):
        padded[k, : len(c)] = c
        valid[k, : len(c)] = True
    take = np.concatenate([np.arange(n), np.zeros(padded_batch_size(n) - n, dtype=int)])
    stacked = HandShape(
        *(np.stack([np.asarray(getattr(sh, f), np.float32) for sh in shapes])[take] for f in HandShape._fields)
    )
    counts = _count_batch(
        jnp.asarray(poses[take], jnp.float32),
        jnp.asarray(cloud_index[take]),
        jnp.asarray(padded),
        jnp.asarray(valid),
        stacked,
        jnp.float32(margin),
    )
    return np.asarray(counts)[:n].astype(int)
