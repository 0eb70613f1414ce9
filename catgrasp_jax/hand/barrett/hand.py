"""The BH8-282 as a ``Hand`` description: three fingers, the spread as its pre-shape, one motor
command per finger driving a proximal and a coupled distal servo (package docstring)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from catgrasp_jax.hand.barrett.build import BarrettNames, add_barrett
from catgrasp_jax.hand.barrett.dims import BARRETT, BarrettDims, coupled_distal, servo_table
from catgrasp_jax.hand.base import Hand

__all__ = ["BarrettHand"]


@dataclass(frozen=True)
class BarrettHand(Hand):
    """The BH8-282 of ``dims``. Finger joints (``HandNames.joints``): spread 1-2, proximal 1-3, distal
    1-3; actuators: spread, then the driven flex 1-3 (proximal) and tip 1-3 (distal)."""

    name: str = "barrett"
    title: str = "Barrett BH8-282: three fingers, spread 0-180 deg, breakaway distal links"
    dims: BarrettDims = BARRETT

    @property
    def fingers(self) -> int:
        return 3

    @property
    def preshape_names(self) -> tuple[str, ...]:
        return ("spread",)

    @property
    def preshape_range(self) -> tuple[tuple[float, float], ...]:
        return ((0.0, float(self.dims.spread_max)),)

    @property
    def close_max(self) -> float:
        """144 deg: GraspIt!'s DOF limit, the proximal joint's range."""
        return float(self.dims.flex_max)

    @property
    def force_limit(self) -> float:
        """The proximal drive's torque limit [N·m]."""
        return float(self.dims.flex_force)

    @property
    def reach(self) -> float:
        """The fingers (125 mm) and their knuckles' offset (50 mm)."""
        return float(self.dims.proximal + self.dims.distal + self.dims.spread_link)

    @property
    def half_span(self) -> float:
        """The palm plate and the knuckles, 70 mm."""
        return 0.07

    @property
    def force_unit(self) -> str:
        return "N·m"

    def command(self, preshape: np.ndarray) -> dict:
        """The spread, then each finger's motor to 144 deg with the proximal drive's torque limit
        (``close_torque``, as the answers before the hand registry named it)."""
        return {**super().command(preshape), "close_torque": self.force_limit}

    @property
    def pad_friction(self) -> float:
        return float(self.dims.friction)

    @property
    def palm_in_flange(self) -> np.ndarray:
        """The palm plate's back face on the flange: the palm frame ``palm_gap`` + the plate's
        thickness (72 mm) out along the flange's z, no turn."""
        out = np.eye(4)
        out[2, 3] = self.dims.palm_gap + 2.0 * self.dims.palm_half[2]
        return out

    @property
    def tcp(self) -> np.ndarray:
        """The palm frame's origin: the frame planned (GraspIt!'s palm frame); the fingers wrap the
        object around it rather than meeting at a point."""
        return np.zeros(3)

    def add_to(self, spec: mujoco.MjSpec, prefix: str = "hand/") -> BarrettNames:
        return add_barrett(spec, prefix, self.dims)

    def open_joints(self, preshape: Any, xp: Any = np) -> Any:
        """Spread 1 and 2 at the spread, flexion 0, the distal joints at their 40 deg offset."""
        spread = xp.asarray(preshape)[..., :1]
        zeros = xp.zeros_like(spread)
        d0 = zeros + self.dims.distal_offset
        return xp.concatenate([spread, spread, zeros, zeros, zeros, d0, d0, d0], axis=-1)

    def drive(self, command: Any, shares: Any | None, xp: Any = np) -> Any:
        """Proximal targets ``m x share`` and distal targets ``coupled_distal`` of them (breakaway)."""
        command = xp.asarray(command)[..., None]
        motor = command * (xp.ones((self.fingers,), command.dtype) if shares is None else shares)
        return xp.concatenate([motor, coupled_distal(motor, self.dims)], axis=-1)

    def lock(self, joints: Any, shares: Any | None = None, xp: Any = np) -> Any:
        """Each proximal and distal joint where it stalled plus its servo's torque limit over its gain
        (the worm drives hold the squeeze), clipped to the targets' range; a finger that never closed
        (share 0) at its open targets."""
        table = servo_table(self.dims)[1:]
        q = joints[..., 2:8]
        held = xp.clip(q + table[:, 1] / table[:, 0], table[:, 2], table[:, 3]).astype(joints.dtype)
        if shares is None:
            return held
        closed = xp.concatenate([shares, shares], axis=-1) > 0.0
        return xp.where(closed, held, self.drive(xp.zeros(q.shape[:-1], q.dtype), None, xp)).astype(joints.dtype)
