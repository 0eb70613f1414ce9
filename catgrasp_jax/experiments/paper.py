"""§6 as the paper ran it: six novel mugs, the robot's error sources, Table 2's causes, the sign test.

Conditions, fixed before the study was run (the paper's §6.1-6.2 where it says, else stated here):

* **Objects**: the six mugs of ``objects.families`` modelled on the paper's robot set (Fig. 14:
  green, blue, white, yellow, a small white mug, a mug without a handle), imported from their meshes
  as a user's files would be (``family_object``); none is a generator object, none is in the
  training set. Five placements each, three for the mug without a handle: 28 scenes
  (``protocols.placement_poses``: positions on a ±8 cm square, yaws spread over the circle).
* **Model and task**: the shipped mug model, the top task, the palm's z bounded below at 50 mm
  (§6.2); Gaussian-R and Laplace as the paper ran them, Gaussian beside them, and the best-single
  baseline (§4.1) from the same registrations.
* **Robot errors**: ``robot_errors.RobotErrors()`` (Kinect depth noise, hand-eye calibration error,
  arm positioning error, segmentation leftovers); drawn per scene from the scene's seed, the same
  draw for every method.
* **Registration**: ``"upright"`` (the planner's default: a rotation about the table normal and a
  translation on it) and ``"6dof"`` (the paper's FPFH + RANSAC + ICP; a fit may be upside down, as
  the paper's Fig. 17 shows); each a separate run over the same scenes and error draws.
* **Judge**: every grasp executed (``robot_errors.executed``) on the true object at its true pose
  with the full trial (close, lift, hold, six shakes): success, partial (moved, held), failure
  (dropped, or a collision at the start).

Table 2's causes, assigned from the ground truth to every grasp that is not a success, first that
applies:

1. *reachability*: with an arm (``arm=``; ``null`` in the results without one), the grasp's
   pre-grasp, grasp or lift has no IK solution with the links clear of the table and the cloud
   (``arm.reach.ArmLimits``), so the robot never executes it: a failure. The arm stands as in the
   paper's set-up, the table in front of it: its base ``ARM_OFFSET`` (0.70 m) behind the table
   frame's origin along -x, at the table's height, facing +x. ``reach_term`` puts the arm into the
   mixtures' planning (the reach penalty in the solver and the IK check of every candidate); best
   single, the paper's baseline, is checked only after it chose.
2. *registration*: the registered models that carry more than half of the method's weight (the fit
   weights φ for the mixtures, the one chosen model for best single) are misregistered: origin more
   than ``REGISTRATION_POSITION`` from the true object's (both at the footprint centre), or the up axis
   tilted by more than ``REGISTRATION_TILT`` (upside down), compared in the frame the planner saw
   (the truth moved by the hand-eye error: registration is judged as registration, not calibration).
3. *robot error*: the same plan holds on the true object when executed with a perfect calibration and
   arm (``robot_errors.perfect_calibration``) but not as executed: the hand-eye or arm error broke it.
   The paper's robot could not tell this apart; its "other reasons" hold these.
4. *shape dissimilarity*: registration fine, the grasp holds on the registered training models (the
   φ-weighted share of successes on the ``validation_models`` best-weighted fits >= 0.5; best single:
   on its own model) but not on the true object, even without the robot's errors.
5. *other*: the rest (the grasp did not hold on the registered models either).

Statistics (§6.3, footnote 1): outcomes coded 1 / 0 / -1, a two-sided sign test of each method against
best single over the paired scenes (``scoring.sign_test``).

``paper_sweep`` reruns the upright study with the hand-eye error scaled from 0 to 10 mm / 3 deg (the
other sources at their defaults) and returns the not-success rate per method and level; the shape
distance of each mug to its nearest training mug (``shape_distance``) orders Fig. 15's objects.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from tqdm.auto import tqdm

from catgrasp_jax.arm import get_arm
from catgrasp_jax.arm.reach import ArmLimits, Mount
from catgrasp_jax.data import default_model
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.experiments.cases import ExperimentCase, make_case
from catgrasp_jax.experiments.methods import METHODS
from catgrasp_jax.experiments.protocols import placement_poses
from catgrasp_jax.experiments.robot_errors import ErrorDraw, RobotErrors, believed, executed, perfect_calibration
from catgrasp_jax.experiments.scoring import outcome_code, score_grasps, sign_test
from catgrasp_jax.objects.base import GraspObject
from catgrasp_jax.perception.registration import Fit
from catgrasp_jax.planner import PlannerConfig, best_singles, plan_batch, register_many
from catgrasp_jax.planner.candidates import expected_stability, validation_models
from catgrasp_jax.sim.category import simulated
from catgrasp_jax.sim.trial import FAILURE, OUTCOME_NAMES, SUCCESS, TrialConfig
from catgrasp_jax.workspace import Workspace

__all__ = [
    "ARM_OFFSET",
    "PAPER_CAUSES",
    "PAPER_MUGS",
    "REGISTRATION_LEVELS",
    "REGISTRATION_POSITION",
    "REGISTRATION_TILT",
    "SWEEP_LEVELS",
    "PaperCase",
    "misregistered",
    "paper_cases",
    "paper_mugs",
    "paper_placements",
    "paper_sweep",
    "perturb_fits",
    "shape_distance",
]

PAPER_MUGS = tuple(f"mug/paper_{n}" for n in ("green", "blue", "white", "yellow", "small_white", "no_handle"))
PAPER_CAUSES = ("reachability", "registration", "robot error", "shape dissimilarity", "other")
REGISTRATION_POSITION = 0.015
#: The arm's base behind the table frame's origin [m] (along -x, at the table's height, facing +x).
ARM_OFFSET = 0.70
REGISTRATION_TILT = float(np.deg2rad(20.0))
#: The hand-eye error levels of ``paper_sweep``: (position σ [m], rotation σ [rad]).
SWEEP_LEVELS = tuple((p, float(np.deg2rad(r))) for p, r in ((0.0, 0.0), (0.0025, 0.75), (0.005, 1.5), (0.01, 3.0)))
#: The registration noise levels of ``paper_sweep(kind="registration")``: (σ [m], σ [rad]) per fit.
REGISTRATION_LEVELS = tuple(
    (p, float(np.deg2rad(r))) for p, r in ((0.0, 0.0), (0.0025, 2.5), (0.005, 5.0), (0.01, 10.0))
)
Z_MIN = 0.05


@dataclasses.dataclass(frozen=True)
class PaperCase:
    """One §6 scene: what the planner gets (``cloud``, ``camera_position``, both in the believed frame)
    and the truth (``case``: the true object, pose and cloud; ``draw``: the robot's errors)."""

    case: ExperimentCase
    cloud: np.ndarray
    camera_position: np.ndarray
    draw: ErrorDraw

    @property
    def name(self) -> str:
        return self.case.name


def paper_mugs(quick: bool = False) -> list[GraspObject]:
    """The six §6 test mugs (``PAPER_MUGS``) imported from their meshes (cached); quick: two of them."""
    from catgrasp_jax.objects.families import family_object

    labels = (PAPER_MUGS[1], PAPER_MUGS[-1]) if quick else PAPER_MUGS
    return [family_object(label) for label in labels]


def paper_cases(mugs: list[GraspObject], errors: RobotErrors = RobotErrors(), seed: int = 0) -> list[PaperCase]:
    """Five placements per mug (three for one without a handle), viewed once each, with ``errors``."""
    cases = []
    for j, mug in enumerate(mugs):
        count = 3 if "no_handle" in mug.name else 5
        for k, pose in enumerate(placement_poses(count, 100 * seed + j)):
            scene_seed = 20_000 + 1000 * seed + 100 * j + k
            case = make_case(
                mug,
                seed=scene_seed,
                pose=pose,
                noise=errors.depth_noise,
                name=f"{mug.name}#{k}",
                table_threshold=errors.table_threshold,
            )
            draw = errors.draw(np.random.default_rng([89, scene_seed]), case.camera_position)
            cases.append(
                PaperCase(case, believed(case.cloud, draw), believed(case.camera_position[None], draw)[0], draw)
            )
    return cases


def _up_angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arccos(np.clip(a[:3, 2] @ b[:3, 2], -1.0, 1.0)))


def misregistered(fit_transform: np.ndarray, truth: np.ndarray) -> bool:
    """Whether a fit (4, 4) is misregistered against the true pose (4, 4) (module docstring, cause 2)."""
    position = float(np.linalg.norm(fit_transform[:3, 3] - truth[:3, 3]))
    return position > REGISTRATION_POSITION or _up_angle(fit_transform, truth) > REGISTRATION_TILT


def shape_distance(obj: GraspObject, training: list[GraspObject], samples: int = 3000) -> float:
    """The symmetric mean surface distance [m] of ``obj`` to its nearest training object, both in their
    own frames (footprint centre at the origin, handle toward +x): how unlike the training set it is."""
    import trimesh
    from scipy.spatial import cKDTree

    def points(o: GraspObject) -> np.ndarray:
        return np.asarray(trimesh.sample.sample_surface(o.mesh, samples, seed=0)[0])

    mine = points(obj)
    tree = cKDTree(mine)
    best = np.inf
    for other in training:
        theirs = points(other)
        d = 0.5 * (cKDTree(theirs).query(mine)[0].mean() + tree.query(theirs)[0].mean())
        best = min(best, float(d))
    return best


def perturb_fits(
    fits: list[Fit], position: float, rotation: float, rng: np.random.Generator, upright: bool = True
) -> list[Fit]:
    """Each fit moved by a random rigid error about its own origin: a translation of σ ``position`` [m]
    per axis and a rotation of σ ``rotation`` [rad] (upright: on the table plane and about its normal,
    so the model still stands on the table; else about a uniformly random axis). The scores stay."""
    from catgrasp_jax.geometry import axis_angle_to_matrix, matrix_to_pose

    out = []
    for fit in fits:
        axis = np.array([0.0, 0.0, 1.0]) if upright else rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        r = np.asarray(axis_angle_to_matrix(axis, rng.normal(0.0, rotation), xp=np)) if rotation > 0 else np.eye(3)
        shift = rng.normal(0.0, position, size=3) if position > 0 else np.zeros(3)
        if upright:
            shift[2] = 0.0
        t = np.array(fit.transform, float)
        t[:3, :3] = r @ t[:3, :3]
        t[:3, 3] = t[:3, 3] + shift
        out.append(fit._replace(transform=t, pose=np.asarray(matrix_to_pose(t, xp=np))))
    return out


def _arm_limits(mount: Mount, cloud: np.ndarray) -> ArmLimits:
    """The arm of the set-up (``ARM_OFFSET``) as limits on poses in the table frame, its links checked
    against the table and the scene's cloud."""
    table_to_base = np.eye(4)
    table_to_base[0, 3] = ARM_OFFSET
    cloud_base = np.asarray(cloud, float) + table_to_base[:3, 3]
    lift = np.array([0.0, 0.0, TrialConfig().lift_height])
    return ArmLimits(mount, table_to_base, 0.10, lift, table_to_base, cloud_base)


def _truth(case: PaperCase) -> np.ndarray:
    """The true pose (4, 4) in the frame the planner saw: E ∘ T_true."""
    from catgrasp_jax.geometry import pose_to_matrix

    return case.draw.hand_eye @ np.asarray(pose_to_matrix(case.case.pose, xp=np), float)


def paper_placements(
    registration: str = "upright",
    errors: RobotErrors = RobotErrors(),
    seed: int = 0,
    quick: bool = False,
    progress: bool = True,
    config: PlannerConfig | None = None,
    mugs: list[GraspObject] | None = None,
    registration_noise: tuple[float, float] = (0.0, 0.0),
    arm: Mount | str | None = None,
    reach_term: bool = True,
) -> dict:
    """The §6 study under ``errors`` with ``registration`` "upright" or "6dof" (module docstring);
    ``registration_noise`` (position σ [m], rotation σ [rad]) perturbs every fit (``perturb_fits``);
    ``arm`` (a ``Mount`` or a registered arm's name) counts reachability, ``reach_term`` plans with it."""
    if registration not in ("upright", "6dof"):
        raise CatgraspInputError(f"registration is 'upright' or '6dof', not {registration!r}")
    config = PlannerConfig(z_min=Z_MIN) if config is None else config
    config = dataclasses.replace(
        config, registration=dataclasses.replace(config.registration, upright=registration == "upright")
    )
    trial = TrialConfig.quick() if quick else TrialConfig()
    model = default_model("mug")
    mugs = paper_mugs(quick) if mugs is None else mugs
    cases = paper_cases(mugs, errors, seed)
    if quick:
        cases = [cases[int(i)] for i in np.unique(np.linspace(0, len(cases) - 1, 3).round())]
    t0 = time.perf_counter()
    clouds = [c.cloud for c in cases]
    viewpoints = [c.camera_position for c in cases]
    mount = Mount.make(get_arm(arm)) if isinstance(arm, str) else arm
    limits = [] if mount is None else [_arm_limits(mount, c.cloud) for c in cases]
    workspaces = [Workspace.make().with_arm(a) for a in limits] if mount is not None and reach_term else None
    bar = tqdm(total=2 + len(METHODS), desc=f"§6 {registration}", disable=not progress)
    fits = register_many(clouds, model, config.registration, config.seed, config.workers)
    if any(registration_noise):
        rng = np.random.default_rng([97, seed])
        fits = [perturb_fits(f, *registration_noise, rng, registration == "upright") for f in fits]
    bar.update()
    grasps: dict[str, list[tuple[np.ndarray, float, np.ndarray, np.ndarray]]] = {}
    for method in METHODS:
        if method == "best_single":
            picks = best_singles(model, fits, "top")
            grasps[method] = [(b.pose, b.spread, np.array([b.model]), np.ones(1)) for b in picks]
        else:
            plans = plan_batch(
                clouds, model, "top", config, fits=fits, density=method, viewpoints=viewpoints, workspaces=workspaces
            )
            grasps[method] = []
            for p in plans:
                on = validation_models(p.fit_weights, config.validation_models)
                grasps[method].append((p.pose, p.spread, on, p.fit_weights))
        bar.update()
    # Every trial in two calls: on the truth as executed and with a perfect robot, and on the models.
    keys = [(k, m) for k in range(len(cases)) for m in METHODS]
    poses = np.stack([grasps[m][k][0] for k, m in keys])
    unreachable = [""] * len(keys)  # each chosen grasp checked by the arm (the robot's IK) before it runs
    if mount is not None:
        for k in range(len(cases)):
            ns = [n for n, (kk, _) in enumerate(keys) if kk == k]
            for n, reason in zip(ns, limits[k].violations(poses[ns]), strict=True):
                unreachable[n] = reason
    spreads = np.array([grasps[m][k][1] for k, m in keys])
    truth_cases = [cases[k].case for k, _ in keys]
    commanded = [executed(p, cases[k].draw) for p, (k, _) in zip(poses, keys, strict=True)]
    perfect = [perfect_calibration(p, cases[k].draw) for p, (k, _) in zip(poses, keys, strict=True)]
    both = score_grasps(
        truth_cases * 2,
        np.stack(commanded + perfect),
        np.concatenate([spreads, spreads]),
        trial,
        hand=model.hand,
        physics=model.physics,
    )
    actual, ideal = both[: len(keys)], both[len(keys) :]
    jobs = [(n, int(i)) for n, (k, m) in enumerate(keys) for i in grasps[m][k][2]]
    sim = simulated(model)
    res = sim.run_trials(
        np.stack([poses[n] for n, _ in jobs]),
        object_poses=np.stack([fits[keys[n][0]][i].pose for n, i in jobs]),
        spread=np.array([spreads[n] for n, _ in jobs]),
        object_index=np.array([i for _, i in jobs]),
        config=trial,
    )
    bar.update()
    bar.close()
    on_models: dict[int, list[tuple[int, int]]] = {}
    for (n, i), o in zip(jobs, res.outcome, strict=True):
        on_models.setdefault(n, []).append((i, int(o)))
    rows = []
    for n, (k, m) in enumerate(keys):
        case, (pose, _, on, weights) = cases[k], grasps[m][k]
        truth = _truth(case)
        bad = np.array([misregistered(f.transform, truth) for f in fits[k]])
        if m == "best_single":
            share_bad = float(bad[int(on[0])])
        else:
            share_bad = float(np.sum(weights[bad]))
        tried = on_models[n]
        w = np.ones(1) if m == "best_single" else weights[[i for i, _ in tried]]
        models_hold = expected_stability(np.array([o for _, o in tried]), w)
        score = actual[n]
        outcome = FAILURE if unreachable[n] else score.outcome  # an unreachable grasp is never executed
        if outcome == SUCCESS:
            cause = ""
        elif unreachable[n]:
            cause = "reachability"
        elif share_bad > 0.5:
            cause = "registration"
        elif ideal[n].outcome == SUCCESS:
            cause = "robot error"
        elif models_hold >= config.stability_threshold:
            cause = "shape dissimilarity"
        else:
            cause = "other"
        best = int(np.argmin([f.epsilon for f in fits[k]]))
        rows.append(
            {
                "case": case.name,
                "object": case.case.obj.name,
                "method": m,
                "outcome": OUTCOME_NAMES[outcome],
                "code": outcome_code(outcome),
                "unreachable": unreachable[n] if mount is not None else None,
                "epsilon": score.epsilon,
                "perfect_robot_outcome": OUTCOME_NAMES[ideal[n].outcome],
                "held_on_models": models_hold,
                "misregistered_weight": share_bad,
                "best_fit_position_error": float(np.linalg.norm(fits[k][best].transform[:3, 3] - truth[:3, 3])),
                "best_fit_up_error": _up_angle(fits[k][best].transform, truth),
                "cause": cause,
                "pose": [float(x) for x in pose],
            }
        )
    return {
        "experiment": f"paper_placements_{registration}",
        "registration": registration,
        "conditions": {
            "objects": [o.name for o in mugs],
            "scenes": len(cases),
            "task": "top",
            "z_min": config.z_min,
            "model": [o.name for o in model.objects],
            "robot_errors": dataclasses.asdict(errors),
            "registration_noise": list(registration_noise),
            "validation_jitter": config.validation_jitter,
            "arm": None
            if mount is None
            else {"name": mount.arm.name, "offset_m": ARM_OFFSET, "reach_term": reach_term},
            "seed": seed,
            "trial": "quick" if quick else "full",
        },
        "summary": summarise(rows),
        "rows": rows,
        "seconds": time.perf_counter() - t0,
        "quick": quick,
    }


def summarise(rows: list[dict]) -> dict:
    """Per method: outcome counts, the failure and not-success rates, the causes as shares of all
    grasps (Table 2's measure) and the sign test against best single."""
    methods: dict[str, dict] = {}
    base = {r["case"]: r["code"] for r in rows if r["method"] == "best_single"}
    armed = any(r.get("unreachable") is not None for r in rows)
    for m in METHODS:
        mine = [r for r in rows if r["method"] == m]
        if not mine:
            continue
        n = len(mine)
        entry = {
            "grasps": n,
            "counts": {o: int(sum(r["outcome"] == o for r in mine)) for o in OUTCOME_NAMES},
            "failure_rate": float(np.mean([r["code"] == -1 for r in mine])),
            "not_success_rate": float(np.mean([r["code"] != 1 for r in mine])),
            "causes": {
                c: (None if c == "reachability" and not armed else sum(r["cause"] == c for r in mine) / n)
                for c in PAPER_CAUSES
            },
        }
        if m != "best_single" and base:
            entry["sign_test_vs_best_single"] = sign_test(
                np.array([r["code"] for r in mine]), np.array([base[r["case"]] for r in mine])
            )
        methods[m] = entry
    return {
        "methods": methods,
        "sign_test": {
            f"{m}_vs_best_single": methods[m]["sign_test_vs_best_single"]
            for m in methods
            if "sign_test_vs_best_single" in methods[m]
        },
    }


def paper_sweep(
    seed: int = 0,
    quick: bool = False,
    progress: bool = True,
    levels: tuple[tuple[float, float], ...] | None = None,
    mugs: list[GraspObject] | None = None,
    kind: str = "hand_eye",
    skip: tuple[int, ...] = (),
) -> dict:
    """The upright study at each error level (position σ [m], rotation σ [rad]): the not-success and
    failure rates per method and level.

    ``kind="hand_eye"`` (``SWEEP_LEVELS``): the hand-eye calibration error, the other sources at their
    defaults. ``kind="registration"`` (``REGISTRATION_LEVELS``): every fit perturbed
    (``perturb_fits``; each scene's fits independently, as different models misalign differently),
    with a perfect hand-eye calibration (the level at which the methods differ in the hand-eye sweep)
    and the other sources at their defaults. ``skip``: indices of levels not run (their entries are
    left out, e.g. a level another sweep already ran).
    """
    if kind not in ("hand_eye", "registration"):
        raise CatgraspInputError(f"sweep kind is 'hand_eye' or 'registration', not {kind!r}")
    levels = (SWEEP_LEVELS if kind == "hand_eye" else REGISTRATION_LEVELS) if levels is None else levels
    mugs = paper_mugs(quick) if mugs is None else mugs
    out = []
    for n, (position, rotation) in enumerate(tqdm(levels, desc=f"{kind} sweep", disable=not progress)):
        if n in skip:
            continue
        if kind == "hand_eye":
            errors = dataclasses.replace(RobotErrors(), hand_eye_position=position, hand_eye_rotation=rotation)
            result = paper_placements("upright", errors, seed, quick, False, mugs=mugs)
        else:
            errors = dataclasses.replace(RobotErrors(), hand_eye_position=0.0, hand_eye_rotation=0.0)
            result = paper_placements(
                "upright", errors, seed, quick, False, mugs=mugs, registration_noise=(position, rotation)
            )
        out.append(
            {
                "position": position,
                "rotation": rotation,
                "methods": {
                    m: {k: v[k] for k in ("grasps", "not_success_rate", "failure_rate", "causes")}
                    for m, v in result["summary"]["methods"].items()
                },
                "sign_test": result["summary"]["sign_test"],
            }
        )
    return {"experiment": f"paper_sweep_{kind}", "kind": kind, "levels": out, "quick": quick}
