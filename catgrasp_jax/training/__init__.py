"""Training (paper §3, offline phase): demonstrated task grasps, Eq. 6 covariances, category model files.

So far: the category model store (``store.py``).
"""

from catgrasp_jax.training.store import SCHEMA_VERSION, CategoryModel, Demonstration, load_model, save_model

__all__ = ["SCHEMA_VERSION", "CategoryModel", "Demonstration", "load_model", "save_model"]
