"""The default trained category models shipped with the package (mug, bottle, hammer, knife), per hand.

The Barrett's are the output of ``catgrasp train --out catgrasp_jax/data/models`` (the embedded
procedural default sets, seed 0, the default search and Eq. 6 exploration; the full trial schedule,
C MuJoCo), another hand's of ``catgrasp train --hand NAME --out catgrasp_jax/data/models/NAME``, so
that nobody has to wait for training. ``tests/test_default_models.py`` checks that they load,
match the current schema and that their demonstrations are stable again in the C reference trial.
"""

from __future__ import annotations

from pathlib import Path

from catgrasp_jax.errors import CatgraspInputError

__all__ = ["DEFAULT_MODELS", "SHIPPED_HANDS", "default_model", "default_model_path"]

DEFAULT_MODELS = ("mug", "bottle", "hammer", "knife")
_ROOT = Path(__file__).resolve().parent / "models"


def _shipped_hands() -> tuple[str, ...]:
    """The Barrett, and every registered hand with a folder of models here."""
    from catgrasp_jax.hand.registry import HANDS

    return ("barrett", *(name for name in HANDS if name != "barrett" and (_ROOT / name).is_dir()))


#: The hands whose default models ship.
SHIPPED_HANDS = _shipped_hands()


def default_model_path(category: str, hand: str | None = None) -> Path:
    """The directory of the shipped model of ``category`` for ``hand`` (default the Barrett)."""
    from catgrasp_jax.hand.registry import get_hand

    if category not in DEFAULT_MODELS:
        raise CatgraspInputError(f"no default model for {category!r}; the package ships {list(DEFAULT_MODELS)}")
    name = get_hand(hand).name
    if name not in SHIPPED_HANDS:
        raise CatgraspInputError(
            f"no default models for the {name} hand (shipped: {', '.join(SHIPPED_HANDS)}); "
            f"train one: catgrasp train --hand {name} --out DIR"
        )
    return _ROOT / category if name == "barrett" else _ROOT / name / category


def default_model(category: str, hand: str | None = None):
    """Load the shipped ``CategoryModel`` of ``category`` for ``hand`` (default the Barrett)."""
    from catgrasp_jax.training.store import load_model

    return load_model(default_model_path(category, hand))
