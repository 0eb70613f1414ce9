"""The BH8-282's numbers (``BarrettDims``), its distal coupling and its servo table (package docstring)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BARRETT", "BarrettDims", "coupled_distal", "servo_table"]


@dataclass(frozen=True)
class BarrettDims:
    """Geometry, masses and servo settings of the hand (SI units: m, kg, N·m, rad)."""

    finger_mount_x: float = 0.025
    mount_z: float = -0.001
    spread_link: float = 0.050
    thumb_y: float = -0.050
    proximal: float = 0.070
    distal: float = 0.055
    proximal_offset: float = np.deg2rad(5.0)
    distal_offset: float = np.deg2rad(40.0)
    distal_ratio: float = 1.0 / 3.0
    flex_max: float = np.deg2rad(144.0)
    spread_max: float = np.pi
    proximal_radius: float = 0.0095
    distal_radius: float = 0.0085
    palm_half: tuple[float, float, float] = (0.045, 0.045, 0.035)
    palm_gap: float = 0.002
    palm_mass: float = 0.80
    link_mass: float = 0.08
    # Servos: position gain [N·m/rad], torque limit [N·m], joint damping [N·m·s/rad].
    flex_kp: float = 15.0
    flex_force: float = 3.5
    distal_kp: float = 15.0
    distal_factor: float = 0.75  # the distal drive's torque / the proximal's: 93.75:1 against 125:1
    thumb_factor: float = 1.0
    spread_kp: float = 40.0
    spread_force: float = 10.0
    joint_damping: float = 0.05
    armature: float = 0.002
    # Weld of the palm to its mocap target: time constant [s] and damping ratio.
    weld_solref: tuple[float, float] = (0.01, 1.0)
    friction: float = 1.0


BARRETT = BarrettDims()


def coupled_distal(proximal, dims: BarrettDims = BARRETT):
    """Distal joint angle [rad] for a proximal flexion [rad]: ``theta3 = theta2 / 3 + 40 deg`` (floats,
    NumPy or JAX arrays alike)."""
    return dims.distal_offset + dims.distal_ratio * proximal


def servo_table(dims: BarrettDims = BARRETT) -> np.ndarray:
    """(7, 4) rows [gain N·m/rad, torque limit N·m, lowest target rad, highest target rad] of the
    actuators in ``HandNames.actuators`` order: spread, flex 1-3 (proximal), tip 1-3 (distal)."""
    rows = [[dims.spread_kp, dims.spread_force, 0.0, dims.spread_max]]
    for finger in (1, 2, 3):
        f = dims.thumb_factor if finger == 3 else 1.0
        rows.append([f * dims.flex_kp, f * dims.flex_force, 0.0, dims.flex_max])
    for finger in (1, 2, 3):
        f = dims.thumb_factor if finger == 3 else 1.0
        top = float(coupled_distal(dims.flex_max, dims))
        rows.append([f * dims.distal_kp, f * dims.distal_factor * dims.flex_force, dims.distal_offset, top])
    return np.asarray(rows, dtype=float)
