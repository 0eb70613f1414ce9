"""A category model's training objects as grasp-trial setups, built once per model and passed down.

The planner validates candidates on the registered training objects: ``simulated(model)`` builds
their trial setups the first time and keeps them in ``model.compiled``; every setup in turn keeps
what the back ends compile for it (``TrialSetup.compiled``: jitted MJX trials, open-hand shapes).
A ``CategoryModel.subset`` or ``replace`` is a new model with its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from catgrasp_jax.category_model import CategoryModel
from catgrasp_jax.sim.api import run_trials
from catgrasp_jax.sim.clearance import HandShape, hand_shape
from catgrasp_jax.sim.quality import QualityOptions
from catgrasp_jax.sim.setup import TrialSetup, build_setup
from catgrasp_jax.sim.trial import TrialConfig, TrialResult

__all__ = ["SimulatedCategory", "simulated"]


@dataclass(frozen=True, eq=False)
class SimulatedCategory:
    """The trial setups of one category model's training objects (``setups[i]`` is object i)."""

    setups: tuple[TrialSetup, ...]

    def hand_shape(self, spread: float) -> HandShape:
        """The open hand at ``spread`` [rad] (``sim.clearance.hand_shape``; the hand is the same in every setup)."""
        return hand_shape(self.setups[0], spread)

    def run_trials(
        self,
        poses: np.ndarray,
        object_poses: np.ndarray,
        spread: np.ndarray,
        object_index: np.ndarray,
        config: TrialConfig = TrialConfig(),
        backend: str = "auto",
        mesh=None,
        quality: QualityOptions = QualityOptions(),
        **options,
    ) -> TrialResult:
        """Trials of palm ``poses`` (N, 6) on the objects ``object_index`` (N,) placed at ``object_poses``
        (N, 6): ``sim.run_trials`` over this category's setups (``options``: the back end's own)."""
        return run_trials(
            list(self.setups),
            poses,
            object_poses=object_poses,
            spread=spread,
            config=config,
            backend=backend,
            object_index=object_index,
            mesh=mesh,
            quality=quality,
            **options,
        )


def simulated(model: CategoryModel) -> SimulatedCategory:
    """``model``'s ``SimulatedCategory`` (its objects with the model's hand, in the model's physics),
    built on first use and kept in ``model.compiled``."""
    return model.compiled.get_or_build(
        "simulated",
        lambda: SimulatedCategory(tuple(build_setup(o, model.physics, hand=model.hand) for o in model.objects)),
    )
