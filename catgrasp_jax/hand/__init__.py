"""The Barrett BH8-282 hand as a MuJoCo model built with ``mujoco.MjSpec``."""

from catgrasp_jax.hand.barrett import (
    BARRETT,
    BarrettDims,
    HandNames,
    add_barrett,
    barrett_spec,
    coupled_distal,
)

__all__ = ["BARRETT", "BarrettDims", "HandNames", "add_barrett", "barrett_spec", "coupled_distal"]
