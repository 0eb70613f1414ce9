"""Graspable objects: procedural category generators and mesh import."""

from catgrasp_jax.objects.base import GraspObject, Part, Primitive
from catgrasp_jax.objects.categories import CATEGORIES, DEFAULT_SET_SIZES, default_set, make_object
from catgrasp_jax.objects.mesh_import import import_mesh, load_mesh, normalise_mesh

__all__ = [
    "CATEGORIES",
    "DEFAULT_SET_SIZES",
    "GraspObject",
    "Part",
    "Primitive",
    "default_set",
    "import_mesh",
    "load_mesh",
    "make_object",
    "normalise_mesh",
]
