"""Training (paper §3, offline phase): demonstrated task grasps, Eq. 6 covariances, category model files.

``tasks.py`` (task seed rules), ``demonstrations.py`` (automatic demonstrations, Eq. 6 exploration),
``train.py`` (``train_category``), ``store.py`` (the model files), ``inspect.py`` (tables, pictures).
"""

from catgrasp_jax.training.store import SCHEMA_VERSION, CategoryModel, Demonstration, load_model, save_model

__all__ = ["SCHEMA_VERSION", "CategoryModel", "Demonstration", "load_model", "save_model"]
