"""SE(3) poses, Euler angles with wrapping, and rigid transforms.

A grasp pose is the 6-vector ``X = [x, y, z, αx, αy, αz]`` of the paper (§3.1):
the palm frame's position in metres and its orientation as Euler angles in
radians, with

    R = Rz(αz) · Ry(αy) · Rx(αx)

i.e. rotations about the fixed (extrinsic) x, then y, then z axes -- scipy's
``Rotation.from_euler("xyz", ...)`` (lower case = extrinsic).  A pose maps
points from its own frame into the parent frame: ``p_parent = R p + t``.

Angle differences are wrapped to ``[-π, π)`` before any density sees them
(paper §3.3, "we consider the difference between the model and optimized
angles and manually insure that result angles belong to the interval [-π π]").
Note that one rotation has two Euler triples (``(αx+π, π-αy, αz+π)`` is the
same rotation); like the paper, the densities compare triples per axis, so the
components' triples should come from one consistent extraction
(:func:`matrix_to_pose` returns ``αy ∈ [-π/2, π/2]``).

Every function takes any leading batch shape (``(..., 6)`` poses,
``(..., 4, 4)`` matrices), works on NumPy or JAX arrays, and is jit-able.
Units: metres and radians.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

__all__ = [
    "wrap_angle",
    "pose_difference",
    "euler_to_matrix",
    "matrix_to_euler",
    "pose_to_matrix",
    "matrix_to_pose",
    "compose",
    "inverse",
    "compose_poses",
    "inverse_pose",
    "transform_points",
]

_PI = jnp.pi
_TWO_PI = 2.0 * jnp.pi


def wrap_angle(angle: ArrayLike) -> Array:
    """Wrap angles (radians) into ``[-π, π)``; any shape.

    ``π`` itself maps to ``-π``.  The result never leaves the half-open
    interval in the array's own precision.
    """
    angle = jnp.asarray(angle)
    if not jnp.issubdtype(angle.dtype, jnp.floating):
        angle = angle.astype(jnp.result_type(float))
    wrapped = angle - _TWO_PI * jnp.round(angle / _TWO_PI)  # in [-π, π]
    # +π (and rounding just past it) folds to -π: the interval is half-open.
    wrapped = jnp.where(wrapped >= _PI, wrapped - _TWO_PI, wrapped)
    return jnp.where(wrapped < -_PI, wrapped + _TWO_PI, wrapped)


def pose_difference(pose: ArrayLike, reference: ArrayLike) -> Array:
    """``pose - reference`` with the three angle differences wrapped.

    Args:
      pose: ``(..., 6)`` poses ``[x, y, z, αx, αy, αz]`` (m, rad).
      reference: ``(..., 6)``, broadcastable against ``pose``.

    Returns:
      ``(..., 6)``: position difference in metres, angle differences in
      ``[-π, π)`` radians (paper §3.3).
    """
    delta = jnp.asarray(pose) - jnp.asarray(reference)
    return jnp.concatenate([delta[..., :3], wrap_angle(delta[..., 3:])], axis=-1)


def euler_to_matrix(angles: ArrayLike) -> Array:
    """``(..., 3)`` Euler angles (rad) -> ``(..., 3, 3)`` ``Rz(αz) Ry(αy) Rx(αx)``."""
    angles = jnp.asarray(angles)
    cx, cy, cz = (jnp.cos(angles[..., i]) for i in range(3))
    sx, sy, sz = (jnp.sin(angles[..., i]) for i in range(3))
    row0 = jnp.stack([cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx], axis=-1)
    row1 = jnp.stack([sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx], axis=-1)
    row2 = jnp.stack([-sy, cy * sx, cy * cx], axis=-1)
    return jnp.stack([row0, row1, row2], axis=-2)


def matrix_to_euler(rotation: ArrayLike) -> Array:
    """``(..., 3, 3)`` rotation matrices -> ``(..., 3)`` Euler angles (rad).

    Inverse of :func:`euler_to_matrix` with ``αx, αz ∈ [-π, π)`` and
    ``αy ∈ [-π/2, π/2]``.  At gimbal lock (``|αy| = π/2``) the split between
    ``αx`` and ``αz`` is not unique; there this returns ``αz = 0`` and puts the
    whole in-plane rotation into ``αx``, so the matrix still round-trips.
    """
    r = jnp.asarray(rotation)
    cy = jnp.sqrt(r[..., 0, 0] ** 2 + r[..., 1, 0] ** 2)
    ay = jnp.arctan2(-r[..., 2, 0], cy)
    locked = cy < 10.0 * jnp.finfo(r.dtype).eps
    ax = jnp.where(locked, jnp.arctan2(-r[..., 1, 2], r[..., 1, 1]), jnp.arctan2(r[..., 2, 1], r[..., 2, 2]))
    az = jnp.where(locked, 0.0, jnp.arctan2(r[..., 1, 0], r[..., 0, 0]))
    return jnp.stack([wrap_angle(ax), ay, wrap_angle(az)], axis=-1)


def pose_to_matrix(pose: ArrayLike) -> Array:
    """``(..., 6)`` poses (m, rad) -> ``(..., 4, 4)`` homogeneous transforms."""
    pose = jnp.asarray(pose)
    rot = euler_to_matrix(pose[..., 3:])
    top = jnp.concatenate([rot, pose[..., :3, None]], axis=-1)
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], dtype=top.dtype), top.shape[:-2] + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


def matrix_to_pose(matrix: ArrayLike) -> Array:
    """``(..., 4, 4)`` homogeneous transforms -> ``(..., 6)`` poses (m, rad)."""
    matrix = jnp.asarray(matrix)
    return jnp.concatenate([matrix[..., :3, 3], matrix_to_euler(matrix[..., :3, :3])], axis=-1)


def compose(a: ArrayLike, b: ArrayLike) -> Array:
    """``a ∘ b`` for ``(..., 4, 4)`` transforms: apply ``b`` first, then ``a``."""
    return jnp.matmul(jnp.asarray(a), jnp.asarray(b))


def inverse(matrix: ArrayLike) -> Array:
    """Inverse of ``(..., 4, 4)`` rigid transforms (uses ``Rᵀ``, not a general inverse)."""
    matrix = jnp.asarray(matrix)
    rot_t = jnp.swapaxes(matrix[..., :3, :3], -1, -2)
    trans = -jnp.einsum("...ij,...j->...i", rot_t, matrix[..., :3, 3])
    top = jnp.concatenate([rot_t, trans[..., None]], axis=-1)
    return jnp.concatenate([top, matrix[..., 3:, :]], axis=-2)


def compose_poses(a: ArrayLike, b: ArrayLike) -> Array:
    """``a ∘ b`` for ``(..., 6)`` poses; e.g. ``X_ik = T_i ∘ θ_ik`` (world ← model ← hand)."""
    return matrix_to_pose(compose(pose_to_matrix(a), pose_to_matrix(b)))


def inverse_pose(pose: ArrayLike) -> Array:
    """Inverse of ``(..., 6)`` poses."""
    return matrix_to_pose(inverse(pose_to_matrix(pose)))


def transform_points(transform: ArrayLike, points: ArrayLike) -> Array:
    """Apply ``(..., 4, 4)`` transforms to ``(..., N, 3)`` points (metres)."""
    transform = jnp.asarray(transform)
    points = jnp.asarray(points)
    rot = transform[..., None, :3, :3]
    return jnp.einsum("...ij,...j->...i", rot, points) + transform[..., None, :3, 3]
