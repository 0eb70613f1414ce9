"""The plan record: what ``plan`` returns for one scene, as a table and as JSON."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from catgrasp_jax.optimize import MultistartResult
from catgrasp_jax.perception.registration import Fit
from catgrasp_jax.planner.baseline import BestSingle
from catgrasp_jax.planner.candidates import Candidate

__all__ = ["Plan"]


@dataclass
class Plan:
    """What ``plan`` returns (one scene).

    Attributes:
      pose: (6,) the chosen palm pose [m, rad]; spread [rad]. task, density, solver: as asked.
      rule: which choice rule picked it (``RULES``). chosen: its index in ``candidates``.
      candidates: every distinct candidate with its checks. fits: the registration to every model.
      fit_weights: (M,) φ_i normalised to sum 1. best_single: the baseline.
      result: the solver's ``MultistartResult`` (one scene). timings: seconds per stage.
      status: ``"ok"`` when the chosen candidate passed every check (collision-free, inside the
        workspace, expected stability >= the threshold; or, unvalidated, unrejected), else
        ``"refused"``: ``pose`` is then the best of what failed, for inspection, not for a robot.
      reason: why it was refused ("" when ok).
      warning: "" or, for a plan returned although its cloud's membership is in the band just below
        the threshold (``PlannerConfig.membership_band``), what failed and that the expected success
        is lowered for it.
      membership: the cloud's membership score in the category (``perception.membership``; NaN when
        the fits given lack it) and membership_threshold the threshold it was held to.
      expected_success: the chance that the grasp holds the true object: the model's confidence
        model (``planner.confidence``: from the expected stability, the membership, the best fit's
        shares and residual, the fit weights and the checks; fitted on novel families' plans) where
        it ships one, else the chosen candidate's expected stability times the model's calibration
        factor for the task (``success_scale``; 1 for an uncalibrated model); NaN when not validated
        or when no model fits the cloud.
    """

    pose: np.ndarray
    spread: float
    task: str
    density: str
    solver: str
    rule: str
    chosen: int
    candidates: list[Candidate]
    fits: list[Fit]
    fit_weights: np.ndarray
    best_single: BestSingle
    result: MultistartResult
    timings: dict[str, float]
    status: str = "ok"
    reason: str = ""
    membership: float = float("nan")
    membership_threshold: float = 0.0
    expected_success: float = float("nan")
    warning: str = ""

    @property
    def candidate(self) -> Candidate:
        return self.candidates[self.chosen]

    def table(self) -> str:
        """The candidates and their checks as a text table (the chosen one marked ``*``)."""
        cols = "".join(f"{c:>7}" for c in ("x", "y", "z", "ax", "ay", "az"))
        head = f"{'':2}{cols}{'log f':>9}{'stab.':>7}{'pts':>5}  starts / note"
        lines = [head, "-" * len(head)]
        for k, c in enumerate(self.candidates):
            p = c.pose
            mark = "*" if k == self.chosen else ""
            stab = "  -  " if np.isnan(c.stability) else f"{c.stability:5.2f}"
            lines.append(
                f"{mark:2}{p[0]:7.3f}{p[1]:7.3f}{p[2]:7.3f}{p[3]:7.2f}{p[4]:7.2f}{p[5]:7.2f}"
                f"{c.log_objective:9.2f}{stab:>7}{c.penetrating_points:5d}  {list(c.starts)} {c.rejected}"
            )
        b = self.best_single.pose
        lines.append(
            f"{'bs':2}{b[0]:7.3f}{b[1]:7.3f}{b[2]:7.3f}{b[3]:7.2f}{b[4]:7.2f}{b[5]:7.2f}"
            f"{'':9}{'':>7}{'':5}  best single: model {self.best_single.model}"
        )
        return "\n".join(lines)

    def _pose_json(self) -> dict:
        return {"pose": [float(x) for x in self.pose], "spread": float(self.spread)}

    def to_json(self) -> dict:
        """A JSON-ready summary (poses, checks, fits, timings).

        ``"grasp"`` is the pose to execute, ``{"pose": [x y z ax ay az], "spread": rad}``, and ``null``
        when the plan is refused, so that a script that reads the grasp alone cannot execute a refused
        one; ``"inspected"`` is the chosen candidate's pose either way (for a refused plan: the best of
        what failed, for inspection).
        """
        return {
            "status": self.status,
            "reason": self.reason,
            "warning": self.warning,
            "membership": None if np.isnan(self.membership) else float(self.membership),
            "membership_threshold": float(self.membership_threshold),
            "expected_success": None if np.isnan(self.expected_success) else float(self.expected_success),
            "grasp": self._pose_json() if self.status == "ok" else None,
            "inspected": self._pose_json(),
            "task": self.task,
            "density": self.density,
            "solver": self.solver,
            "rule": self.rule,
            "chosen": int(self.chosen),
            "candidates": [
                {
                    "pose": [float(x) for x in c.pose],
                    "spread": float(c.spread),
                    "starts": [int(s) for s in c.starts],
                    "log_objective": float(c.log_objective),
                    "stability": None if np.isnan(c.stability) else float(c.stability),
                    "outcomes": [int(o) for o in c.outcomes],
                    "epsilons": [float(e) for e in c.epsilons],
                    "validated_on": [int(v) for v in c.validated_on],
                    "penetrating_points": int(c.penetrating_points),
                    "rejected": c.rejected,
                }
                for c in self.candidates
            ],
            "fits": [
                {
                    "pose": [float(x) for x in f.pose],
                    "epsilon": f.epsilon,
                    "sigma": f.sigma,
                    "inlier_fraction": f.inlier_fraction,
                    "explained": None if np.isnan(f.explained) else f.explained,
                    "coverage": None if np.isnan(f.coverage) else f.coverage,
                    "blind_coverage": None if np.isnan(f.blind_coverage) else f.blind_coverage,
                    "see_through": None if np.isnan(f.see_through) else f.see_through,
                }
                for f in self.fits
            ],
            "fit_weights": [float(w) for w in self.fit_weights],
            "best_single": {
                "pose": [float(x) for x in self.best_single.pose],
                "spread": self.best_single.spread,
                "model": int(self.best_single.model),
                "quality": float(self.best_single.quality),
            },
            "timings": {k: round(float(v), 4) for k, v in self.timings.items()},
        }
