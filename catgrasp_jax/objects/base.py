"""What every graspable object carries: collision primitives, a watertight mesh, mass properties.

Frames and units (docs/design.md): metres, kilograms; the object frame has its origin at the centre of the
object's footprint on the table (the table top is z = 0 when the object rests upright) and z up.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import trimesh

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import quaternion_from_z

__all__ = ["Part", "Primitive", "GraspObject", "capsule_between", "mass_properties"]

PrimitiveType = Literal["capsule", "box", "mesh"]


@dataclass(frozen=True)
class Primitive:
    """One collision geom in the object frame.

    Attributes:
      type: ``"capsule"`` (size = [radius, half length, 0], axis = local z), ``"box"`` (size = half
        extents) or ``"mesh"`` (a convex piece: ``vertices`` (V, 3), size unused).
      pos: (3,) centre [m]. quat: (4,) orientation, w first.
    """

    type: PrimitiveType
    size: np.ndarray
    pos: np.ndarray
    quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    vertices: np.ndarray | None = None


@dataclass(frozen=True)
class Part:
    """A watertight piece of the visual mesh with its material density [kg/m^3]."""

    mesh: trimesh.Trimesh
    density: float


def capsule_between(a: np.ndarray, b: np.ndarray, radius: float) -> tuple[Primitive, trimesh.Trimesh]:
    """A capsule primitive from point ``a`` to ``b`` [m] and its watertight mesh."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    length = float(np.linalg.norm(b - a))
    quat = quaternion_from_z(b - a, np, scalar_first=True) if length > 1e-12 else np.array([1.0, 0.0, 0.0, 0.0])
    prim = Primitive("capsule", np.array([radius, length / 2.0, 0.0]), (a + b) / 2.0, quat)
    mesh = trimesh.creation.capsule(height=length, radius=radius, count=[12, 12])
    transform = np.eye(4)
    transform[:3, :3] = trimesh.transformations.quaternion_matrix(quat)[:3, :3]
    transform[:3, 3] = (a + b) / 2.0
    mesh.apply_transform(transform)
    return prim, mesh


def mass_properties(parts: list[Part]) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], centre of mass (3,) [m] and inertia (3, 3) about it [kg m^2] of the union of parts.

    Overlapping parts are counted twice where they overlap (a few percent for the joints of handles).
    """
    masses, coms, inertias = [], [], []
    for part in parts:
        mesh = part.mesh.copy()
        mesh.density = part.density
        masses.append(float(mesh.mass))
        coms.append(np.asarray(mesh.center_mass))
        inertias.append(np.asarray(mesh.moment_inertia))
    mass = float(np.sum(masses))
    com = np.sum([m * c for m, c in zip(masses, coms, strict=False)], axis=0) / mass
    inertia = np.zeros((3, 3))
    for m, c, i in zip(masses, coms, inertias, strict=False):
        r = c - com
        inertia += i + m * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
    return mass, com, inertia


@dataclass(frozen=True)
class GraspObject:
    """A graspable object: collision primitives (for MuJoCo/MJX), a watertight mesh, mass properties.

    Attributes:
      name, category: identifiers (``category`` is one of ``catgrasp_jax.objects.CATEGORIES`` or
        ``"imported"``).
      params: the generator parameters that made it (SI units), for reports.
      primitives: collision geoms in the object frame; within a procedural category their number and
        types are fixed, so MJX can batch over objects by swapping sizes and positions.
      parts: watertight visual pieces with densities; ``mesh`` is their concatenation.
      mass [kg], com (3,) [m], inertia (3, 3) [kg m^2] about the centre of mass, object frame.
      surface: the visual surface when it is not the parts' (an imported mesh that is still open
        after repair: rendered, sampled and registered as it is, while its mass properties come
        from a closed version; ``objects.mesh_import``); None: ``mesh`` is the parts'.
    """

    name: str
    category: str
    params: dict[str, float]
    primitives: tuple[Primitive, ...]
    parts: tuple[Part, ...]
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    surface: trimesh.Trimesh | None = None

    @property
    def mesh(self) -> trimesh.Trimesh:
        """The visual surface: ``surface`` when given, else all parts as one triangle mesh (every
        part is watertight on its own)."""
        if self.surface is not None:
            return self.surface
        return trimesh.util.concatenate([p.mesh for p in self.parts])

    @functools.cached_property
    def bounds(self) -> np.ndarray:
        """(2, 3) the visual surface's lower and upper corners [m], object frame (kept: the planner's
        size checks read every training object's on every scene)."""
        bounds = np.array(self.mesh.bounds, dtype=float)
        bounds.setflags(write=False)
        return bounds

    @property
    def max_radius(self) -> float:
        """Largest distance [m] from the centre of mass to the surface (GraspIt's torque scale)."""
        vertices = np.asarray(self.mesh.vertices)
        return float(np.max(np.linalg.norm(vertices - self.com, axis=1)))

    @property
    def topology(self) -> tuple[str, ...]:
        """The primitive types in order, a mesh piece named by a digest of its vertices: objects with
        equal topology batch together in MJX, which swaps a primitive's size and pose per object but
        not a mesh's vertices (two imported objects of as many convex pieces stay apart)."""
        return tuple(p.type if p.vertices is None else f"mesh:{_vertex_digest(p.vertices)}" for p in self.primitives)

    def sample_surface(self, count: int, seed: int = 0) -> np.ndarray:
        """(count, 3) points [m] sampled uniformly on the visual surface, object frame."""
        points, _ = trimesh.sample.sample_surface(self.mesh, count, seed=seed)
        return np.asarray(points)


def _vertex_digest(vertices: np.ndarray) -> str:
    return hashlib.sha1(np.ascontiguousarray(vertices, dtype=np.float64).tobytes()).hexdigest()[:16]


def build_object(
    name: str,
    category: str,
    params: dict[str, float],
    primitives: list[Primitive],
    parts: list[Part],
    surface: trimesh.Trimesh | None = None,
) -> GraspObject:
    """Assemble and check a ``GraspObject``; mass properties come from the (watertight) parts, the
    visual surface is ``surface`` when given (it may be open), else the parts."""
    for part in parts:
        if not part.mesh.is_watertight:
            raise CatgraspInputError(f"object {name!r}: a visual part is not watertight")
    if not parts:
        raise CatgraspInputError(f"object {name!r}: no watertight part to take the mass from")
    mass, com, inertia = mass_properties(parts)
    if not (np.isfinite(mass) and mass > 0):
        raise CatgraspInputError(f"object {name!r}: mass {mass} is not positive")
    return GraspObject(
        name=name,
        category=category,
        params=dict(params),
        primitives=tuple(primitives),
        parts=tuple(parts),
        mass=mass,
        com=com,
        inertia=inertia,
        surface=surface,
    )
