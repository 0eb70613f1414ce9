"""The online pipeline (paper §3, Fig. 1) and the best-single baseline (§4.1), one module per stage.

``plan(cloud, model, task)`` takes the observed object cloud (world = table frame, metres; the table
already removed, see ``perception.segment_object``), a trained ``CategoryModel`` and a task, and
returns a ``Plan``. ``plan_batch`` (``planner.pipeline``) calls the stages in order:

1. **Registration** (``perception.fanout.register_many``): every cloud checked, then registered to
   every training model i (``perception.registration``): T_i and the fit scores ε_i, σ_i (Eq. 4).
2. **Mixture** (``planner.mixture``, Eq. 2): components X_ik = T_i ∘ θ_ik with weights
   ψ(q_ik)·φ(ε_i, σ_i); Σ_ik from training (Eq. 6), its position block rotated into the world.
3. **Multistart** optimisation (``optimize.solve``, §3.3): one start per model at its highest-weight
   component, L-BFGS by default (Nelder-Mead as the paper's baseline), the palm kept above ``z_min``
   by the softplus bound (the paper's robot: 50 mm; here 30 mm by default because the mugs' side
   grasps sit at 55 % of a 9-12 cm height; the fingers' reach below the palm is checked by the
   trial's table contact instead); the scenes split over the devices of a mesh.
4. **Candidates** (``planner.candidates``, beyond the paper, which validated nothing online): the
   distinct start results, checked against the observed cloud (the open hand and its approach),
   the table and the workspace, then validated by the grasp trial (``sim.run_trials``: Warp or MJX on a GPU,
   C MuJoCo on a CPU; the full ``TrialConfig()`` schedule by default: the short one, 0.25 s shakes,
   passes top grasps that the full one sees twist out of the hand) on the best-fitting registered
   training models (``sim.category``): their *expected stability*.
5. **Choice** (``planner.choice``): the candidate with the highest objective among the unrejected
   ones whose expected stability is at least ``stability_threshold``; when none passes, the most
   stable unrejected one; when every candidate is rejected, the most stable of all. ``Plan.rule``
   says which rule chose; ``Plan.status`` is "ok" for the first rule and "refused" (with
   ``Plan.reason``) otherwise, or when the cloud's membership (``perception.membership``) is below
   ``min_membership``: not an object of the category at all. The record is ``planner.record.Plan``.

The planner never sees the true object: it takes only the cloud, the model and the settings (a test
runs it with every evaluation-only object absent from its inputs). Settings: ``planner.config``.
"""

from catgrasp_jax.perception.fanout import check_cloud, object_size_range, register_many, registration_pool
from catgrasp_jax.planner.baseline import BestSingle, best_single, best_singles
from catgrasp_jax.planner.candidates import APPROACH_STEP, Candidate, approach_path
from catgrasp_jax.planner.choice import RULES, STATUSES, membership
from catgrasp_jax.planner.config import (
    DEFAULT_MIN_MEMBERSHIP,
    PlannerConfig,
    check_task,
    membership_threshold,
    objective_config,
    success_scale,
)
from catgrasp_jax.planner.mixture import build_scene_for, build_scenes_for
from catgrasp_jax.planner.pipeline import plan, plan_batch
from catgrasp_jax.planner.record import Plan

__all__ = [
    "APPROACH_STEP",
    "DEFAULT_MIN_MEMBERSHIP",
    "RULES",
    "STATUSES",
    "BestSingle",
    "Candidate",
    "Plan",
    "PlannerConfig",
    "approach_path",
    "best_single",
    "best_singles",
    "build_scene_for",
    "build_scenes_for",
    "check_cloud",
    "check_task",
    "membership",
    "membership_threshold",
    "object_size_range",
    "objective_config",
    "plan",
    "plan_batch",
    "register_many",
    "registration_pool",
    "success_scale",
]
