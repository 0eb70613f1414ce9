"""Headless pictures of a grasp setup (matplotlib, no display or GL needed).

``draw_state`` draws the object's mesh, the hand's collision capsules and palm box, the table and
the contacts (points with their inward normals) for a MuJoCo state; ``render_trial`` runs one trial
with the C reference and draws its start, grasp and end.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from catgrasp_jax.hand import Hand, get_hand
from catgrasp_jax.plots.files import new_figure, save_figure
from catgrasp_jax.sim.mujoco_backend import run_trial_steps
from catgrasp_jax.sim.setup import TrialSetup
from catgrasp_jax.sim.trial import OUTCOME_NAMES, TrialConfig, make_schedule

__all__ = ["draw_state", "render_hand", "render_trial"]


def _capsule_mesh(p0, p1, radius, n=10):
    axis = p1 - p0
    length = np.linalg.norm(axis)
    z = axis / max(length, 1e-12)
    x = np.cross(z, [1.0, 0, 0] if abs(z[0]) < 0.9 else [0, 1.0, 0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.cos(ang)[:, None] * x + np.sin(ang)[:, None] * y
    quads = []
    for i in range(n):
        j = (i + 1) % n
        quads.append([p0 + radius * ring[i], p0 + radius * ring[j], p1 + radius * ring[j], p1 + radius * ring[i]])
    return quads


def _box_faces(center, rot, half):
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    v = center + (signs * half) @ rot.T
    faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    return [[v[i] for i in f] for f in faces]


def draw_state(
    ax,
    setup: TrialSetup,
    qpos: np.ndarray,
    title: str = "",
    contacts: bool = True,
    mocap_pose: np.ndarray | None = None,
) -> None:
    """Draw the setup at ``qpos`` into a 3-D matplotlib axis (metres)."""
    m = setup.model
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    if mocap_pose is not None:
        d.mocap_pos[setup.mocap] = mocap_pose[:3]
        d.mocap_quat[setup.mocap] = mocap_pose[3:]
    mujoco.mj_forward(m, d)
    # Object mesh, moved to the object's pose.
    mesh = setup.obj.mesh
    if len(mesh.faces) > 3000:
        try:  # trimesh's decimation needs the optional fast_simplification package
            mesh = mesh.simplify_quadric_decimation(face_count=3000)
        except (ImportError, AttributeError):
            pass  # drawn whole: slower, same picture
    rot = d.xmat[setup.object_body].reshape(3, 3)
    pos = d.xpos[setup.object_body]
    verts = mesh.vertices @ rot.T + pos
    ax.add_collection3d(
        Poly3DCollection(verts[mesh.faces], facecolor=(0.9, 0.6, 0.35, 0.55), edgecolor="none", linewidth=0)
    )
    quads = []
    for gid in setup.hand_geoms:
        gtype, size = m.geom_type[gid], m.geom_size[gid]
        c, r = d.geom_xpos[gid], d.geom_xmat[gid].reshape(3, 3)
        if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
            half = size[1] * r[:, 2]
            quads += _capsule_mesh(c - half, c + half, size[0])
        elif gtype == mujoco.mjtGeom.mjGEOM_BOX:
            quads += _box_faces(c, r, size)
    ax.add_collection3d(Poly3DCollection(quads, facecolor=(0.35, 0.4, 0.5, 0.8), edgecolor=(0.2, 0.2, 0.25, 0.4)))
    if contacts:
        hand, obj = set(setup.hand_geoms.tolist()), set(setup.object_geoms.tolist())
        for k in range(d.ncon):
            con = d.contact[k]
            pair = {int(con.geom1), int(con.geom2)}
            if con.dist < 0 and pair & hand and pair & obj:
                n = con.frame[:3] * (1.0 if int(con.geom1) in hand else -1.0)
                ax.scatter(*con.pos, color="crimson", s=14, depthshade=False)
                ax.quiver(*con.pos, *(0.02 * n), color="crimson", linewidth=1)
    center = d.xpos[setup.object_body] + np.array([0, 0, 0.06])
    span = 0.14
    g = np.linspace(-span, span, 2)
    gx, gy = np.meshgrid(g + center[0], g + center[1])
    ax.plot_surface(gx, gy, np.zeros_like(gx), color=(0.7, 0.7, 0.7), alpha=0.25)
    ax.set_xlim(center[0] - span, center[0] + span)
    ax.set_ylim(center[1] - span, center[1] + span)
    z0 = max(center[2] - span, -0.01)  # the table at the bottom, the z range as long as the others
    ax.set_zlim(z0, z0 + 2 * span)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title, fontsize=9)


def render_trial(
    setup: TrialSetup,
    pose: np.ndarray,
    path: str | Path,
    spread: float | None = None,
    object_pose: np.ndarray | None = None,
    config=None,
    views: tuple[float, float] = (20.0, -60.0),
) -> Path:
    """Run one reference trial of ``pose`` and write a PNG of its start, grasp and end; returns the path."""
    config = config or TrialConfig()
    sched = make_schedule(setup, config)
    every = 10
    res, traj = run_trial_steps(setup, pose, object_pose, spread, config, record_every=every)
    worst = int(np.argmax(traj.world_outcomes))
    directions = ("+x", "-x", "+y", "-y", "+z", "-z")
    end = "end" if sched.worlds == 1 else f"end of the worst disturbance ({directions[worst]})"
    frames = {
        "placed": traj.qpos[0],
        "closed": traj.qpos[sched.close_steps // every - 1],
        end: traj.world_ends[worst],
    }
    fig = new_figure(figsize=(12, 4.4))
    for k, (label, qpos) in enumerate(frames.items()):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        draw_state(ax, setup, qpos, title=label)
        ax.view_init(*views)
    fig.suptitle(
        f"{setup.obj.name}: {OUTCOME_NAMES[int(res.outcome)]}, epsilon {float(res.epsilon):.3f}, "
        f"{int(res.contacts)} contacts, shift {1000 * float(res.shift):.1f} mm"
    )
    return save_figure(fig, path)


def render_hand(
    path: str | Path,
    spread: float = 0.0,
    closings: tuple[float, ...] = (0.0, 0.5, 0.9),
    hand: str | Hand | None = None,
    seconds: float = 0.6,
) -> Path:
    """Draw a registered hand alone (default the Barrett) at several closings, to check its kinematics.

    Each panel starts the hand open at the pre-shape ``spread`` (the Barrett's finger spread [rad];
    ignored by a hand without a pre-shape DOF) and runs its closing program (``Hand.drive``) to
    ``closing x close_max`` for ``seconds`` of MuJoCo with nothing to grasp, so the picture shows the
    fingers where the hand's own actuators take them (the Barrett's breakaway coupling, the 2F-85's
    linkage)."""
    hand = get_hand(hand)
    spec, names = hand.spec()
    m = spec.compile()
    d = mujoco.MjData(m)
    preshape = np.full(len(hand.preshape_names), spread)
    joints = [int(m.joint(j).qposadr[0]) for j in names.joints]
    pre = len(hand.preshape_names)
    fig = new_figure(figsize=(4.2 * len(closings), 4.4))
    for k, closing in enumerate(closings):
        mujoco.mj_resetData(m, d)
        d.qpos[joints] = hand.open_joints(preshape)
        d.ctrl[:pre] = hand.preshape_controls(preshape)
        d.ctrl[pre:] = hand.drive(np.float64(closing * hand.close_max), None)
        for _ in range(int(round(seconds / m.opt.timestep))):
            mujoco.mj_step(m, d)
        quads = []
        for gid in range(m.ngeom):
            c, r, size = d.geom_xpos[gid], d.geom_xmat[gid].reshape(3, 3), m.geom_size[gid]
            if m.geom_type[gid] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                half = size[1] * r[:, 2]
                quads += _capsule_mesh(c - half, c + half, size[0])
            elif m.geom_type[gid] == mujoco.mjtGeom.mjGEOM_BOX:
                quads += _box_faces(c, r, size)
        ax = fig.add_subplot(1, len(closings), k + 1, projection="3d")
        ax.add_collection3d(Poly3DCollection(quads, facecolor=(0.4, 0.45, 0.55, 0.85), edgecolor=(0.2, 0.2, 0.2, 0.3)))
        ax.quiver(0, 0, 0, 0, 0, 0.05, color="crimson")
        lim = 0.19
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_zlim(-0.1, 0.2)
        ax.set_box_aspect((2 * lim, 2 * lim, 0.3))  # the spans' ratio: equal axes
        ax.view_init(22, -55)
        title = f"closing {100 * closing:.0f} %"
        if pre:
            title += f", {hand.preshape_names[0]} {np.rad2deg(spread):.0f} deg"
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"{hand.name} (collision geometry; red arrow: approach +z)")
    return save_figure(fig, path)
