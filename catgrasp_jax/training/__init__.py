"""Training (paper §3, offline phase): demonstrated task grasps, Eq. 6 covariances, category model files.

``tasks.py`` (task seed rules), ``demonstrations.py`` (automatic demonstrations, Eq. 6 exploration),
``train.py`` (``train_category``), ``store.py`` (the model files), ``inspect.py`` (tables, pictures).

``from catgrasp_jax.training import train_category`` imports the physics (MuJoCo) on first use only,
so that reading and writing model files stays light.
"""

from catgrasp_jax.training.store import SCHEMA_VERSION, CategoryModel, Demonstration, load_model, save_model

__all__ = ["SCHEMA_VERSION", "CategoryModel", "Demonstration", "load_model", "save_model", "train_category"]


def __getattr__(name: str):
    if name == "train_category":
        from catgrasp_jax.training.train import train_category

        return train_category
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
