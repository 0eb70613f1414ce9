"""Hands: the ``Hand`` description the trial reads (``hand.base``), the registered hands by name
(``hand.registry``), one folder per hand (``hand.barrett``: the BH8-282)."""

from catgrasp_jax.hand.barrett import (
    BARRETT,
    BarrettDims,
    BarrettHand,
    BarrettNames,
    add_barrett,
    barrett_spec,
    coupled_distal,
)
from catgrasp_jax.hand.base import Hand, HandNames
from catgrasp_jax.hand.registry import DEFAULT_HAND, HANDS, get_hand

__all__ = [
    "BARRETT",
    "DEFAULT_HAND",
    "HANDS",
    "BarrettDims",
    "BarrettHand",
    "BarrettNames",
    "Hand",
    "HandNames",
    "add_barrett",
    "barrett_spec",
    "coupled_distal",
    "get_hand",
]
