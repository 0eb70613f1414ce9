"""A trained category as data: its training objects, their clouds, its demonstrations, its hand and physics.

``CategoryModel`` is what training produces (``training.train``), what the planner, the trials of its
scenes (``sim.category``) and the experiments read, and what ``training.store`` writes and loads. It
sits below all of them and imports none: a model is plain data (NumPy arrays, ``objects.base``
objects, the ``physics.PhysicsConfig`` its demonstrations were found stable in, the hand's registry
name).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from catgrasp_jax.compiled import Compiled
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects.base import GraspObject
from catgrasp_jax.physics import PhysicsConfig

__all__ = ["CategoryModel", "Demonstration"]


@dataclass(frozen=True)
class Demonstration:
    """One demonstrated task grasp of one training object (object frame; metres, radians).

    Attributes:
      object_index: which training object. task: the task label.
      theta: (6,) palm pose in the object frame. spread: the hand's one pre-shape DOF (the Barrett's
        finger spread [rad]); 0 for a hand without one (a parallel gripper). On disk it is named by
        the hand (``to_json``'s ``preshape``).
      quality: q_ik, the grasp's epsilon (> 0 for a stable grasp). outcome: its trial outcome code.
      sigma: (6,) per-DOF standard deviations of Eq. 6 (Sigma_ik = diag(sigma^2)); NaN until explored.
      resolution: (6,) the width of the bracket left per DOF (Eq. 6's edge search) (same units as theta).
      source: "search" (found automatically) or "file" (a user's demonstration).
    """

    object_index: int
    task: str
    theta: np.ndarray
    spread: float
    quality: float
    outcome: int
    sigma: np.ndarray = field(default_factory=lambda: np.full(6, np.nan))
    resolution: np.ndarray = field(default_factory=lambda: np.full(6, np.nan))
    source: str = "search"

    def to_json(self, preshape_names: Sequence[str] = ("spread",)) -> dict:
        """The record of ``model.json``; the pre-shape under ``preshape_names`` (the hand's; none for
        a gripper, whose ``spread`` is 0)."""
        return {
            "object_index": int(self.object_index),
            "task": self.task,
            "theta": [float(x) for x in self.theta],
            "preshape": {name: float(self.spread) for name in preshape_names[:1]},
            "quality": float(self.quality),
            "outcome": int(self.outcome),
            "sigma": [float(x) for x in self.sigma],
            "resolution": [float(x) for x in self.resolution],
            "source": self.source,
        }

    @classmethod
    def from_json(cls, d: dict, preshape_names: Sequence[str] = ("spread",)) -> Demonstration:
        """``to_json``'s record, or a version-1 one (``"spread"``)."""
        if "preshape" in d:
            values = dict(d["preshape"])
            spread = float(values[preshape_names[0]]) if preshape_names else 0.0
        else:
            spread = float(d["spread"])
        return cls(
            object_index=int(d["object_index"]),
            task=str(d["task"]),
            theta=np.asarray(d["theta"], dtype=float),
            spread=spread,
            quality=float(d["quality"]),
            outcome=int(d["outcome"]),
            sigma=np.asarray(d["sigma"], dtype=float),
            resolution=np.asarray(d["resolution"], dtype=float),
            source=str(d.get("source", "search")),
        )


@dataclass(frozen=True)
class CategoryModel:
    """A trained category: training objects, their registration clouds and demonstrations.

    Attributes:
      category: its name. objects: the training objects; clouds: (M_i, 3) each one's registration
        cloud [m], object frame. demonstrations: the task grasps (``Demonstration``).
      objective: psi / phi and the other objective parameters used. hand: the hand the grasps were
        demonstrated with (a ``hand.registry`` name). tasks: the category's tasks.
      physics: the trial physics the demonstrations were found stable in (recorded in the store;
        every scene of this model is built with it). info: free-form facts of its training.
    """

    category: str
    objects: tuple[GraspObject, ...]
    clouds: tuple[np.ndarray, ...]
    demonstrations: tuple[Demonstration, ...]
    objective: dict[str, float | str]
    hand: str = "barrett_bh8_282"
    tasks: tuple[str, ...] = ()
    info: dict[str, str | float] = field(default_factory=dict)
    physics: PhysicsConfig = PhysicsConfig()
    #: What was built for this model to run (its trial scenes, ``sim.category.simulated``), kept with
    #: it; not compared, not saved, and new for every ``replace``/``subset``.
    compiled: Compiled = field(default_factory=Compiled, init=False, compare=False, repr=False)

    def demos_for(self, task: str) -> list[Demonstration]:
        return [d for d in self.demonstrations if d.task == task]

    def subset(self, keep: Sequence[int]) -> CategoryModel:
        """The model of the training objects ``keep`` only (e.g. leave-one-out), demonstrations re-indexed."""
        keep = [int(i) for i in keep]
        if not keep or any(not 0 <= i < len(self.objects) for i in keep) or len(set(keep)) != len(keep):
            raise CatgraspInputError(f"keep must be distinct indices in [0, {len(self.objects)}), got {keep}")
        new = {old: k for k, old in enumerate(keep)}
        demos = tuple(
            replace(d, object_index=new[d.object_index]) for d in self.demonstrations if d.object_index in new
        )
        return replace(
            self,
            objects=tuple(self.objects[i] for i in keep),
            clouds=tuple(self.clouds[i] for i in keep),
            demonstrations=demos,
        )
