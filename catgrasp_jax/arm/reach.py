"""A hand on an arm: which palm poses the arm reaches, with which joint configurations.

``Mount`` places the arm's base in the robot's base frame (identity: the arm base *is* the robot
base) and the hand's palm frame in the flange frame (``BARRETT_ON_FLANGE``: the palm plate's back
on the flange, the palm frame 72 mm out along the flange's z). Then

* ``flange_targets``: palm poses (robot base frame) -> flange poses (arm base frame);
* ``reach_sphere``: the shell the wrist point (the last hinge's origin, on the flange's axis)
  sweeps around the shoulder, ``r_min <= |w - s| <= r_max`` over the joint ranges (sampled once
  per mount). Every reachable palm pose has its wrist point in the shell; the converse fails near
  the limits, which the IK decides. The planner's differentiable reach term (``optimize.Bounds``)
  is built on it;
* ``arm_path``: the joint configurations of a grasp's pre-grasp, grasp and lift poses (the grasp
  first from the preferred configuration, the other two seeded from it so the arm moves little
  between them), their manipulability, and what blocks them: a pose the IK does not reach, the
  arm's link capsules below the table or through the observed cloud.

Units: metres and radians; poses ``(4, 4)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from catgrasp_jax.arm.ik import IKOptions, IKResult, seed_table, solve
from catgrasp_jax.arm.kinematics import Arm, flange_pose, hinge_frames
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import inverse, pose_to_matrix

__all__ = [
    "BARRETT_ON_FLANGE",
    "ArmLimits",
    "ArmPath",
    "Mount",
    "ReachSphere",
    "arm_path",
    "HAND_REACH",
    "flange_targets",
    "link_clearance",
    "reach_refusal",
    "reach_sphere",
]


def _palm_on_flange() -> tuple[tuple[float, ...], ...]:
    from catgrasp_jax.hand.barrett import BarrettHand

    return tuple(map(tuple, BarrettHand().palm_in_flange))  # the palm plate's back face on the flange


#: The BH8-282's palm frame in the flange frame: 72 mm along the flange's z (palm gap 2 mm + the
#: 70 mm palm plate of ``hand.barrett``), no turn.
BARRETT_ON_FLANGE = _palm_on_flange()


def _tuple4(m: np.ndarray) -> tuple[tuple[float, ...], ...]:
    m = np.asarray(m, dtype=float)
    if (
        m.shape != (4, 4)
        or not np.all(np.isfinite(m))
        or not np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-6)
    ):
        raise CatgraspInputError(f"a mount transform must be a finite rigid (4, 4) matrix, got {m.tolist()}")
    return tuple(map(tuple, m))


@dataclass(frozen=True)
class Mount:
    """An arm and a hand on it (hashable).

    Attributes:
      arm: the ``Arm``. arm_in_base: (4, 4) the arm's base in the robot's base frame.
      palm_in_flange: (4, 4) the hand's palm frame in the flange frame (the TCP offset).
    """

    arm: Arm
    arm_in_base: tuple[tuple[float, ...], ...] = field(default=tuple(map(tuple, np.eye(4))))
    palm_in_flange: tuple[tuple[float, ...], ...] = BARRETT_ON_FLANGE

    @classmethod
    def make(cls, arm: Arm, arm_in_base: np.ndarray | None = None, palm_in_flange: np.ndarray | None = None) -> Mount:
        """A checked mount (rigid transforms; defaults: identity and ``BARRETT_ON_FLANGE``)."""
        base = np.eye(4) if arm_in_base is None else arm_in_base
        palm = np.asarray(BARRETT_ON_FLANGE) if palm_in_flange is None else palm_in_flange
        return cls(arm, _tuple4(base), _tuple4(palm))

    @property
    def base_matrix(self) -> np.ndarray:
        return np.asarray(self.arm_in_base)

    @property
    def palm_matrix(self) -> np.ndarray:
        return np.asarray(self.palm_in_flange)


def flange_targets(mount: Mount, palm_poses: np.ndarray) -> np.ndarray:
    """``(..., 4, 4)`` palm poses in the robot base -> flange poses in the arm's base frame."""
    base_inv = inverse(mount.base_matrix, np)
    return base_inv @ np.asarray(palm_poses, dtype=float) @ inverse(mount.palm_matrix, np)


class ReachSphere(NamedTuple):
    """The wrist point's shell, in the robot base frame.

    Attributes:
      centre: (3,) the shoulder [m]. offset: (3,) the wrist point in the palm frame [m] (so
      ``w = R_palm @ offset + p_palm``). r_min, r_max: the shell's radii [m].
    """

    centre: np.ndarray
    offset: np.ndarray
    r_min: float
    r_max: float

    def distance(self, palm_poses: np.ndarray) -> np.ndarray:
        """``(...,)``: the wrist point's distance from the shoulder for palm poses ``(..., 4, 4)``."""
        palm_poses = np.asarray(palm_poses, dtype=float)
        wrist = palm_poses[..., :3, :3] @ self.offset + palm_poses[..., :3, 3]
        return np.linalg.norm(wrist - self.centre, axis=-1)


@lru_cache(maxsize=16)
def reach_sphere(mount: Mount, samples: int = 20000) -> ReachSphere:
    """``ReachSphere`` of ``mount``: radii from ``samples`` configurations within the limits (seed 0),
    widened by 1 %, so that it errs toward letting the IK decide."""
    arm = mount.arm
    q = np.random.default_rng(0).uniform(arm.lower_array, arm.upper_array, size=(samples, arm.dof))
    frames, _ = hinge_frames(arm, q, np)
    shoulder, wrist = frames[:, arm.shoulder, :3, 3], frames[:, -1, :3, 3]
    radius = np.linalg.norm(wrist - shoulder, axis=-1)
    base = mount.base_matrix
    centre = base[:3, :3] @ shoulder[0] + base[:3, 3]
    # the wrist point (the last hinge's origin) in the flange frame: arm.flange back along its z
    in_flange = np.array([0.0, 0.0, -arm.flange, 1.0])
    offset = (inverse(mount.palm_matrix, np) @ in_flange)[:3]
    return ReachSphere(centre, offset, float(radius.min()) * 0.99, float(radius.max()) * 1.01)


class ArmPath(NamedTuple):
    """The arm's configurations for a grasp's poses.

    Attributes:
      names: the poses' names ("pre_grasp", "grasp", "lift"). q: (3, n) [rad].
      flange: (3, 4, 4) the flange poses in the robot base frame. manipulability: (3,) (K.3).
      position_error: (3,) [m], rotation_error: (3,) [rad]: the IK's residuals.
      reason: "" when every pose is reached and clear, else why not.
    """

    names: tuple[str, ...]
    q: np.ndarray
    flange: np.ndarray
    manipulability: np.ndarray
    position_error: np.ndarray
    rotation_error: np.ndarray
    reason: str

    @property
    def ok(self) -> bool:
        return not self.reason

    def to_json(self, mount: Mount) -> dict:
        return {
            "name": mount.arm.name,
            "ok": self.ok,
            "reason": self.reason,
            "joint_names": [f"joint{i + 1}" for i in range(mount.arm.dof)],
            "joints": {n: [float(v) for v in q] for n, q in zip(self.names, self.q, strict=True)},
            "manipulability": {n: float(m) for n, m in zip(self.names, self.manipulability, strict=True)},
            "flange": {n: [[float(v) for v in row] for row in f] for n, f in zip(self.names, self.flange, strict=True)},
            "tcp_in_flange": [[float(v) for v in row] for row in mount.palm_matrix],
            "arm_in_base": [[float(v) for v in row] for row in mount.base_matrix],
        }


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances ``(P,)`` from ``points (P, 3)`` to the segment ``a``-``b``."""
    ab = b - a
    t = np.clip((points - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def link_clearance(
    mount: Mount, q: np.ndarray, table_to_base: np.ndarray | None = None, cloud_base: np.ndarray | None = None
) -> str:
    """ "" when the links from the shoulder to the wrist (capsules of ``arm.link_radius`` between the
    hinge origins) stay above the table plane and off the observed cloud (``(P, 3)``, robot base),
    else what they hit. The last link (wrist to flange, beside the hand) is the hand's to check."""
    arm = mount.arm
    frames, _ = hinge_frames(arm, q, np)
    base = mount.base_matrix
    origins = frames[:, :3, 3] @ base[:3, :3].T + base[:3, 3]
    for i in range(arm.shoulder, arm.dof - 1):
        a, b, radius = origins[i], origins[i + 1], arm.link_radius[i]
        if table_to_base is not None:
            normal, point = table_to_base[:3, 2], table_to_base[:3, 3]
            height = min(float((a - point) @ normal), float((b - point) @ normal))
            if height < radius:
                return f"arm link {i + 1} reaches {radius - height:.3f} m into the table"
        if cloud_base is not None and len(cloud_base):
            gap = float(_segment_distance(cloud_base, a, b).min()) - radius
            if gap < 0.0:
                return f"arm link {i + 1} passes {-gap:.3f} m through the observed object"
    return ""


def _blocked(
    mount: Mount, name: str, result: IKResult, i: int, table_to_base: np.ndarray | None, cloud_base: np.ndarray | None
) -> str:
    """Why pose ``name`` (entry ``i`` of ``result``) is not done: unsolved by the IK, or its links in the
    table or the cloud (not the lift's: lifted, the object moves with the hand); "" when it is."""
    label = name.replace("_", "-")
    if not result.solved[i]:
        return (
            f"unreachable by the arm: its IK leaves the {label} pose {1e3 * float(result.position_error[i]):.1f} mm"
            f" / {float(result.rotation_error[i]):.3f} rad away"
        )
    cloud = None if name == "lift" else cloud_base
    blocked = link_clearance(mount, np.asarray(result.q[i], float), table_to_base, cloud)
    return f"the arm at the {label}: {blocked}" if blocked else ""


def arm_path(
    mount: Mount,
    poses: dict[str, np.ndarray],
    q_ref: np.ndarray | None = None,
    table_to_base: np.ndarray | None = None,
    cloud_base: np.ndarray | None = None,
    options: IKOptions = IKOptions(),
) -> ArmPath:
    """The arm's configurations for palm ``poses`` (robot base frame; "grasp" required, solved first
    from ``q_ref`` (default home); the others from the grasp's solution), and what blocks them."""
    if "grasp" not in poses:
        raise CatgraspInputError("arm_path needs the 'grasp' pose")
    names = ("grasp",) + tuple(n for n in poses if n != "grasp")
    palms = np.stack([np.asarray(poses[n], dtype=float) for n in names])
    targets = flange_targets(mount, palms)
    first = solve(mount.arm, targets[:1], q_ref, options)
    rest = solve(mount.arm, targets[1:], first.q[0], options) if len(names) > 1 else None
    result = first if rest is None else IKResult(*(np.concatenate([a, b]) for a, b in zip(first, rest, strict=True)))
    reason = ""
    for i, name in enumerate(names):
        if reason := _blocked(mount, name, result, i, table_to_base, cloud_base):
            break
    _, flanges = hinge_frames(mount.arm, result.q.astype(float), np)
    flanges = mount.base_matrix @ flanges
    order = [names.index(n) for n in poses]  # back to the caller's order
    pick = lambda a: np.asarray(a)[order]  # noqa: E731
    return ArmPath(
        tuple(poses),
        pick(result.q).astype(float),
        pick(flanges),
        pick(result.manipulability).astype(float),
        pick(result.position_error).astype(float),
        pick(result.rotation_error).astype(float),
        reason,
    )


class ArmLimits(NamedTuple):
    """An arm as a workspace limit (``workspace.Workspace.arm``): its reach shell for the solver and
    its IK as the exact check of a candidate's grasp, pre-grasp and lift poses.

    Attributes:
      mount: the ``Mount``. frame_to_base: (4, 4) the poses' frame -> the robot base
        (``in_frame`` keeps it current). approach_distance: the pre-grasp's distance back along the
        approach [m]. lift: (3,) the lift's displacement in the robot base frame [m] (zero: none).
      table_to_base: (4, 4) the table frame in the robot base, or None; cloud_base: (P, 3) the
        observed object in the robot base, or None: what the links are checked against.
    """

    mount: Mount
    frame_to_base: np.ndarray = np.eye(4)
    approach_distance: float = 0.10
    lift: np.ndarray = np.zeros(3)
    table_to_base: np.ndarray | None = None
    cloud_base: np.ndarray | None = None

    def in_frame(self, frame_to_new: np.ndarray) -> ArmLimits:
        """The same limits for poses in another frame (``Workspace.in_frame``)."""
        return self._replace(frame_to_base=self.frame_to_base @ inverse(np.asarray(frame_to_new, float), np))

    def sphere_in_frame(self) -> tuple[np.ndarray, np.ndarray, float, float]:
        """``(centre, offset, r_min, r_max)`` of ``reach_sphere`` with the centre in the poses' frame."""
        sphere = reach_sphere(self.mount)
        to_frame = inverse(self.frame_to_base, np)
        return to_frame[:3, :3] @ sphere.centre + to_frame[:3, 3], sphere.offset, sphere.r_min, sphere.r_max

    def palm_poses(self, poses: np.ndarray) -> dict[str, np.ndarray]:
        """``(K, 6)`` poses in the poses' frame -> the pre-grasp, grasp and lift palm poses
        ``(K, 4, 4)`` in the robot base (the lift left out when ``lift`` is zero)."""
        grasp = self.frame_to_base @ pose_to_matrix(np.asarray(poses, float), np)
        back = np.eye(4)
        back[2, 3] = -self.approach_distance
        out = {"pre_grasp": grasp @ back, "grasp": grasp}
        if np.any(self.lift != 0.0):
            lift = grasp.copy()
            lift[:, :3, 3] += self.lift
            out["lift"] = lift
        return out

    def violations(self, poses: np.ndarray, options: IKOptions = IKOptions()) -> list[str]:
        """For ``(K, 6)`` poses: "" where the arm reaches every pose of the grasp with its links clear
        of the table and the cloud (``link_clearance``), else the reason (the IK batched over the
        candidates)."""
        palms = self.palm_poses(poses)
        count = len(poses)
        grasp = solve(self.mount.arm, flange_targets(self.mount, palms["grasp"]), None, options)
        names = [n for n in palms if n != "grasp"]
        others = np.concatenate([palms[n] for n in names]) if names else np.zeros((0, 4, 4))
        rest = solve(self.mount.arm, flange_targets(self.mount, others), np.tile(grasp.q, (len(names), 1)), options)
        out = []
        for k in range(count):
            reason = ""
            checks = [("grasp", grasp, k)] + [(n, rest, j * count + k) for j, n in enumerate(names)]
            for name, result, i in checks:
                if reason := _blocked(self.mount, name, result, i, self.table_to_base, self.cloud_base):
                    break
            out.append(reason)
        return out


#: How far beyond the palm origin a hand still grasps an object [m] (the BH8-282's fingers, about
#: 0.12 m, and some margin): ``reach_refusal`` refuses objects beyond it.
HAND_REACH = 0.15


def reach_refusal(mount: Mount, cloud_base: np.ndarray) -> str:
    """ "" when some point of the observed object (``(P, 3)``, robot base) is within the arm's reach,
    else "unreachable: ..." with the nearest point toward it that the hand reaches (before any
    planning: a placement out of reach costs no solver time)."""
    sphere = reach_sphere(mount)
    palm_reach = sphere.r_max + float(np.linalg.norm(sphere.offset)) + HAND_REACH
    gaps = np.linalg.norm(np.asarray(cloud_base, float) - sphere.centre, axis=1)
    nearest = int(np.argmin(gaps))
    if gaps[nearest] <= palm_reach:
        return ""
    direction = (cloud_base[nearest] - sphere.centre) / gaps[nearest]
    toward = sphere.centre + direction * palm_reach
    text = (
        f"unreachable: the object's nearest point is {gaps[nearest]:.2f} m from the {mount.arm.name} arm's "
        f"shoulder, whose hand reaches {palm_reach:.2f} m; the nearest reachable point toward it is "
        f"({toward[0]:.3f}, {toward[1]:.3f}, {toward[2]:.3f}) m in the base frame"
    )
    if (palm := nearest_reachable_palm(mount, direction)) is not None:
        p, a = palm[:3, 3], palm[:3, 2]
        text += (
            f"; a palm pose the arm reaches there: position ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m, "
            f"approach ({a[0]:.2f}, {a[1]:.2f}, {a[2]:.2f})"
        )
    return text


def nearest_reachable_palm(mount: Mount, direction: np.ndarray) -> np.ndarray | None:
    """A palm pose ``(4, 4)`` (robot base) as far out along ``direction`` from the shoulder as the arm
    reaches, approaching along ``direction`` (four turns about it tried), checked by the IK; when
    none of the tried distances (97 % of the shell's outer radius down to 50 %) is reached, the seed
    table's reached pose nearest the line's far end (``_table_palm``); None only when no table pose
    approaches within 60 deg of ``direction``."""
    sphere = reach_sphere(mount)
    direction = np.asarray(direction, float) / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, direction)
    x /= np.linalg.norm(x)
    y = np.cross(direction, x)
    palms = []  # farthest first; at each distance four turns about the approach (a wrist joint's range has a gap)
    for scale in (0.97, 0.9, 0.8, 0.7, 0.6, 0.5):
        for turn in (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi):
            palm = np.eye(4)
            xt = np.cos(turn) * x + np.sin(turn) * y
            palm[:3, :3] = np.stack([xt, np.cross(direction, xt), direction], axis=1)
            # the wrist point sits |offset| behind the palm along the approach
            palm[:3, 3] = sphere.centre + direction * (scale * sphere.r_max + float(np.linalg.norm(sphere.offset)))
            palms.append(palm)
    result = solve(mount.arm, flange_targets(mount, np.stack(palms)))
    hits = np.flatnonzero(result.solved)
    if hits.size:
        return palms[int(hits[0])]
    return _table_palm(mount, direction)


def _table_palm(mount: Mount, direction: np.ndarray) -> np.ndarray | None:
    """The IK seed table's palm pose (forward kinematics of a configuration within the limits, so
    reached by construction) nearest the far point along ``direction``, among those approaching
    within 60 deg of it; None when none does. The fallback of ``nearest_reachable_palm`` for arms
    whose wrist cannot point along the line itself (the Panda's joint 6 cannot bend the hand back
    past its fifth link)."""
    sphere = reach_sphere(mount)
    q, _ = seed_table(mount.arm)
    palms = mount.base_matrix @ flange_pose(mount.arm, q.astype(float), np) @ mount.palm_matrix
    far = sphere.centre + direction * (sphere.r_max + float(np.linalg.norm(sphere.offset)))
    aligned = palms[:, :3, 2] @ direction >= 0.5
    if not aligned.any():
        return None
    gaps = np.where(aligned, np.linalg.norm(palms[:, :3, 3] - far, axis=1), np.inf)
    return palms[int(np.argmin(gaps))]
