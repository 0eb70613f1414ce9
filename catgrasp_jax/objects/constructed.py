"""Mugs and cups built another way than the generators: a revolved wall profile and a swept handle.

The procedural generators (``objects/mug.py``) build their collision shape from capsules; a user's
mug is a triangle mesh. These are triangle meshes made the way a CAD or modelling tool makes them,
for trying the planner on shapes that are no generator's seed (the novel-object studies hold them
apart from training and calibration):

* the body: a closed wall profile in (r, z) (the outer wall from the base up, an optional rim lip,
  the inner wall down to the floor, the base) revolved about z: one watertight solid with its cavity;
* the handle: a circular tube swept along an arc in the x-z plane (C), a closed loop (ring) or three
  straight legs (square), its ends sunk into the wall: a second watertight body (the mesh is
  multi-part, as many downloaded mugs are; ``import_mesh`` decomposes the whole).

Dimensions are those of products (metres; capacities to the rim): an espresso cup 5.5 cm tall and
5.6 cm across (80 ml), a straight 370 ml mug 8 x 9.5 cm, a tapered diner mug with a rim lip, a tall
13 cm latte mug with a square handle, a thick-walled mug with a ring handle, a 530 ml travel mug
without a handle; walls 2.5-6 mm. ``CUPS`` names them; ``constructed_cup(name)`` builds one;
``capacity(spec)`` is the cavity's volume.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from catgrasp_jax.errors import CatgraspInputError

__all__ = ["CUPS", "CupSpec", "capacity", "constructed_cup", "revolved_body", "swept_handle", "tube"]


@dataclass(frozen=True)
class CupSpec:
    """A cup's shape [m]: radii at the base and the rim (outer), height, wall and base thickness, a rim
    lip (extra outer radius at the top, 0 for none), and the handle: ``"c"``, ``"ring"``, ``"square"``
    or ``"none"``, its reach from the wall, its tube radius, and the heights of its ends (shares of the
    height)."""

    bottom_radius: float
    top_radius: float
    height: float
    wall: float
    base: float
    lip: float = 0.0
    handle: str = "c"
    reach: float = 0.025
    tube: float = 0.005
    span: tuple[float, float] = (0.25, 0.8)


#: Cups of product dimensions (module docstring).
CUPS: dict[str, CupSpec] = {
    "espresso": CupSpec(0.025, 0.028, 0.055, 0.004, 0.006, handle="c", reach=0.016, tube=0.0035, span=(0.3, 0.8)),
    "straight": CupSpec(0.040, 0.040, 0.095, 0.0035, 0.007, handle="c", reach=0.028),
    "tapered": CupSpec(0.034, 0.045, 0.090, 0.003, 0.006, lip=0.002, handle="c", reach=0.026),
    "tall": CupSpec(0.036, 0.040, 0.130, 0.003, 0.008, handle="square", reach=0.025, span=(0.3, 0.75)),
    "thick_ring": CupSpec(0.042, 0.042, 0.085, 0.006, 0.008, handle="ring", reach=0.022, tube=0.007),
    "travel": CupSpec(0.033, 0.040, 0.150, 0.0025, 0.006, handle="none"),
}


def revolved_body(spec: CupSpec, sections: int = 64) -> trimesh.Trimesh:
    """The cup's body: its closed wall profile revolved about z (watertight, the cavity open at the top)."""
    r0, r1, h, t, b = spec.bottom_radius, spec.top_radius, spec.height, spec.wall, spec.base
    if not (0 < t < min(r0, r1) and 0 < b < h):
        raise CatgraspInputError(f"a cup's wall ({t} m) and base ({b} m) must be thinner than its radius and height")
    inner = lambda z: r0 + (r1 - r0) * z / h - t  # noqa: E731  (the inner wall's radius at height z)
    profile = [(0.0, 0.0), (r0, 0.0), (r1, h - 0.004 if spec.lip else h)]
    if spec.lip:
        profile += [(r1 + spec.lip, h - 0.002), (r1 + spec.lip, h)]
    profile += [(inner(h), h), (inner(b), b), (0.0, b), (0.0, 0.0)]
    return trimesh.creation.revolve(np.asarray(profile), sections=sections)


def tube(path: np.ndarray, radius: float, sides: int = 12, closed: bool = False) -> trimesh.Trimesh:
    """A watertight tube of ``radius`` around the polyline ``path`` (K, 3): rings of ``sides`` points,
    end caps as fans (or joined into a loop when ``closed``). The rings' frame holds y fixed for a path
    in the x-z plane (a handle), else the axis least along the path."""
    k = len(path)
    tangents = np.gradient(path, axis=0) if not closed else np.roll(path, -1, axis=0) - np.roll(path, 1, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    if np.all(np.abs(tangents[:, 1]) < 1e-9):
        ref = np.array([0.0, 1.0, 0.0])  # a path in the x-z plane: y is normal to every tangent
    else:
        ref = np.eye(3)[int(np.argmin(np.max(np.abs(tangents), axis=0)))]
        ref = ref - tangents.mean(axis=0) * (ref @ tangents.mean(axis=0))
        ref /= np.linalg.norm(ref)
    normal = np.cross(tangents, ref)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    a = 2 * np.pi * np.arange(sides) / sides
    rings = path[:, None] + radius * (np.cos(a)[None, :, None] * normal[:, None] + np.sin(a)[None, :, None] * ref)
    vertices = rings.reshape(-1, 3)
    faces = []
    segments = k if closed else k - 1
    for i in range(segments):
        j = (i + 1) % k
        for s in range(sides):
            p, q = i * sides + s, i * sides + (s + 1) % sides
            p2, q2 = j * sides + s, j * sides + (s + 1) % sides
            faces += [[p, p2, q], [q, p2, q2]]
    if not closed:
        start, end = len(vertices), len(vertices) + 1
        vertices = np.vstack([vertices, path[0], path[-1]])
        for s in range(sides):
            faces.append([start, (s + 1) % sides, s])
            faces.append([end, (k - 1) * sides + s, (k - 1) * sides + (s + 1) % sides])
    mesh = trimesh.Trimesh(vertices, np.asarray(faces), process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def swept_handle(spec: CupSpec, samples: int = 24) -> trimesh.Trimesh | None:
    """The handle on the +x side (None for ``handle="none"``): a tube along a C arc, a ring or three
    straight legs in the x-z plane, its ends 2 mm inside the outer wall."""
    if spec.handle == "none":
        return None
    z0, z1 = spec.span[0] * spec.height, spec.span[1] * spec.height
    wall_x = lambda z: spec.bottom_radius + (spec.top_radius - spec.bottom_radius) * z / spec.height - 0.002  # noqa: E731
    centre_z, half = 0.5 * (z0 + z1), 0.5 * (z1 - z0)
    x0 = wall_x(centre_z)
    if spec.handle in ("c", "ring"):
        closed = spec.handle == "ring"
        if closed:  # a ring whose inner side is sunk half the wall's thickness into the wall
            a = np.linspace(0.0, 2 * np.pi, samples, endpoint=False)
            inside = x0 + 0.002 - 0.5 * spec.wall + spec.tube
            x = inside + 0.5 * spec.reach * (1.0 + np.cos(a))
        else:  # a C whose two ends meet the wall
            a = np.linspace(-np.pi / 2, np.pi / 2, samples)
            x = x0 + spec.reach * np.cos(a)
        path = np.stack([x, np.zeros_like(a), centre_z + half * np.sin(a)], axis=1)
        if not closed:
            path[[0, -1], 0] = [wall_x(path[0, 2]), wall_x(path[-1, 2])]
        return tube(path, spec.tube, closed=closed)
    if spec.handle == "square":
        corners = np.array(
            [[wall_x(z1), 0, z1], [x0 + spec.reach, 0, z1], [x0 + spec.reach, 0, z0], [wall_x(z0), 0, z0]]
        )
        path = np.concatenate(
            [np.linspace(corners[i], corners[i + 1], samples // 3, endpoint=i == 2) for i in range(3)]
        )
        return tube(path, spec.tube)
    raise CatgraspInputError(f"handle must be 'c', 'ring', 'square' or 'none', got {spec.handle!r}")


def constructed_cup(name: str) -> trimesh.Trimesh:
    """The cup ``CUPS[name]`` as one triangle mesh (body and handle, two watertight parts) [m], z up,
    standing on z = 0, the handle toward +x."""
    if name not in CUPS:
        raise CatgraspInputError(f"no constructed cup {name!r}; there are {sorted(CUPS)}")
    spec = CUPS[name]
    parts = [revolved_body(spec)] + [h for h in [swept_handle(spec)] if h is not None]
    return trimesh.util.concatenate(parts)


def capacity(spec: CupSpec) -> float:
    """The cavity's volume [m^3] from the floor to the rim (the inner wall's frustum)."""
    h = spec.height - spec.base
    ra = spec.bottom_radius + (spec.top_radius - spec.bottom_radius) * spec.base / spec.height - spec.wall
    rb = spec.top_radius - spec.wall
    return float(np.pi * h * (ra * ra + ra * rb + rb * rb) / 3.0)
