"""The hands by name: one folder per hand under ``catgrasp_jax/hand/``, one line here.

To add a hand: write ``hand/<name>/`` with a ``Hand`` subclass (``hand.base``: the MJCF builder, the
closing program, the open pose, the palm frame), add it to ``HANDS`` below; ``tests/test_hands.py``
then checks it closes on a box and holds it, that its negative controls fail, and that MJX agrees
with C MuJoCo on its probe set (docs/architecture.md, "How to add a hand").
"""

from __future__ import annotations

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.hand.barrett import BarrettHand
from catgrasp_jax.hand.base import Hand
from catgrasp_jax.hand.franka import FrankaHand
from catgrasp_jax.hand.robotiq_2f85 import Robotiq2F85

__all__ = ["ALIASES", "DEFAULT_HAND", "HANDS", "get_hand"]

#: Every registered hand by its name.
HANDS: dict[str, Hand] = {hand.name: hand for hand in (BarrettHand(), FrankaHand(), Robotiq2F85())}

#: The paper's hand: what a setup, a model and a plan use unless told.
DEFAULT_HAND = HANDS["barrett"]

#: Other names a hand goes by: the model files written before the registry name the Barrett so.
ALIASES = {"barrett_bh8_282": "barrett"}


def get_hand(hand: str | Hand | None) -> Hand:
    """A registered hand by name or alias (a ``Hand`` passes through; None: ``DEFAULT_HAND``)."""
    if hand is None:
        return DEFAULT_HAND
    if isinstance(hand, Hand):
        return hand
    hand = ALIASES.get(hand, hand)
    if hand not in HANDS:
        raise CatgraspInputError(f"unknown hand {hand!r}; registered: {', '.join(sorted(HANDS))}")
    return HANDS[hand]
