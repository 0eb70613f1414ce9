"""Cups built another way than the generators (a revolved profile, a swept handle): true to their specs."""

import numpy as np
import pytest
import trimesh

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects.constructed import CUPS, CupSpec, capacity, constructed_cup, revolved_body
from catgrasp_jax.objects.mesh_import import normalise_mesh


def _pappus(spec: CupSpec) -> float:
    """The volume of the revolved wall profile by Pappus' theorem (the profile as revolved_body draws it)."""
    r0, r1, h, t, b = spec.bottom_radius, spec.top_radius, spec.height, spec.wall, spec.base
    inner = lambda z: r0 + (r1 - r0) * z / h - t  # noqa: E731
    poly = [(0.0, 0.0), (r0, 0.0), (r1, h - 0.004 if spec.lip else h)]
    if spec.lip:
        poly += [(r1 + spec.lip, h - 0.002), (r1 + spec.lip, h)]
    poly += [(inner(h), h), (inner(b), b), (0.0, b)]
    r, z = np.array(poly).T
    cross = r * np.roll(z, -1) - np.roll(r, -1) * z
    area = 0.5 * cross.sum()
    centroid_r = ((r + np.roll(r, -1)) * cross).sum() / (6.0 * area)
    return float(2.0 * np.pi * centroid_r * area)


@pytest.mark.parametrize("name", sorted(CUPS))
def test_a_constructed_cup_is_its_spec(name):
    spec = CUPS[name]
    mesh = constructed_cup(name)
    parts = mesh.split(only_watertight=False)
    assert len(parts) == (1 if spec.handle == "none" else 2) and all(p.is_watertight for p in parts)
    assert mesh.bounds[0][2] == pytest.approx(0.0, abs=1e-9) and mesh.extents[2] == pytest.approx(spec.height)
    # the revolved body: Pappus' volume, less the 64-gon's shortfall (under 0.2 %)
    body = revolved_body(spec)
    assert body.volume == pytest.approx(_pappus(spec), rel=3e-3) and body.volume < _pappus(spec)
    # the handle reaches out on +x only; the cavity holds what a product of its kind holds
    if spec.handle != "none":
        assert mesh.bounds[1][0] > spec.top_radius + 0.5 * spec.reach
        assert mesh.bounds[0][0] >= -spec.top_radius - spec.lip - 1e-9
        # no part of the handle reaches into the cavity (inside the inner wall)
        handle = max(parts, key=lambda p: p.bounds[1][0])
        assert handle.bounds[0][0] > min(spec.bottom_radius, spec.top_radius) - spec.wall
    assert 0.05e-3 < capacity(spec) < 0.6e-3
    # the import's normalisation keeps it as it is (metres, z up, on the table)
    np.testing.assert_allclose(normalise_mesh(mesh).extents, mesh.extents, atol=1e-9)


def test_the_espresso_cup_and_the_travel_mug_bound_the_set():
    assert capacity(CUPS["espresso"]) < 0.09e-3 < 0.5e-3 < capacity(CUPS["travel"])
    assert CUPS["espresso"].height < 0.06 and CUPS["travel"].height >= 0.15


def test_bad_specs_and_names_are_refused():
    with pytest.raises(CatgraspInputError, match="no constructed cup"):
        constructed_cup("teapot")
    with pytest.raises(CatgraspInputError, match="thinner"):
        revolved_body(CupSpec(0.03, 0.03, 0.09, 0.05, 0.006))
    assert isinstance(constructed_cup("straight"), trimesh.Trimesh)
