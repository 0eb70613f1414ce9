"""The four default trained category models shipped with the package (mug, bottle, hammer, knife).

They are the output of ``catgrasp train --out catgrasp_jax/data/models`` (the embedded procedural
default sets, seed 0, the default search and Eq. 6 exploration; the full trial schedule, C MuJoCo)
so that nobody has to wait for training. ``tests/test_default_models.py`` checks that they load,
match the current schema and that their demonstrations are stable again in the C reference trial.
"""

from __future__ import annotations

from pathlib import Path

from catgrasp_jax.errors import CatgraspInputError

__all__ = ["DEFAULT_MODELS", "default_model", "default_model_path"]

DEFAULT_MODELS = ("mug", "bottle", "hammer", "knife")
_ROOT = Path(__file__).resolve().parent / "models"


def default_model_path(category: str) -> Path:
    """The directory of the shipped model of ``category``."""
    if category not in DEFAULT_MODELS:
        raise CatgraspInputError(f"no default model for {category!r}; the package ships {list(DEFAULT_MODELS)}")
    return _ROOT / category


def default_model(category: str):
    """Load the shipped ``CategoryModel`` of ``category``."""
    from catgrasp_jax.training.store import load_model

    return load_model(default_model_path(category))
