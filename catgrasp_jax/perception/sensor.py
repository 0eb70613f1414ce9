"""Depth sensor noise: the standard Kinect (v1) model, deterministic from a seed.

* axial noise (Nguyen, Izadi & Lovell 2012): sigma_z(z) = 0.0012 + 0.0019 (z - 0.4)^2 m, growing with
  the square of the distance;
* lateral noise: 0.8 px (the same study) as a random shift of each pixel's ray;
* quantisation: the Kinect measures disparity in 1/8 pixel steps, so depth comes in steps of
  dz = k z^2 with k = 2.85e-3 1/m (Khoshelham & Elberink 2012);
* dropouts at grazing angles: a pixel whose surface normal is more than ``grazing_deg`` (default 80
  deg) from the viewing ray returns nothing; between ``grazing_start_deg`` (65) and that, it drops out
  with a probability rising linearly to 1; plus ``dropout`` (1 %) random pixel loss.

Units: metres, degrees where the name says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SensorModel", "apply_sensor"]


@dataclass(frozen=True)
class SensorModel:
    """Parameters of the noise model; ``SensorModel.ideal()`` is noise-free."""

    axial_a: float = 0.0012
    axial_b: float = 0.0019
    axial_z0: float = 0.4
    lateral_px: float = 0.8
    quant_k: float = 2.85e-3
    grazing_start_deg: float = 65.0
    grazing_deg: float = 80.0
    dropout: float = 0.01
    noise: bool = True

    @classmethod
    def ideal(cls) -> SensorModel:
        return cls(noise=False)

    def axial_sigma(self, z: np.ndarray) -> np.ndarray:
        """Standard deviation [m] of the depth at distance z [m]."""
        return self.axial_a + self.axial_b * (np.asarray(z) - self.axial_z0) ** 2


def apply_sensor(depth: np.ndarray, cos_incidence: np.ndarray, sensor: SensorModel, seed: int = 0) -> np.ndarray:
    """Noisy depth (H, W) [m, 0 = no return] from the true depth and |cos| of the incidence angle.

    Lateral noise is applied by the caller (it moves rays, not depths); see ``views.partial_view``.
    """
    depth = np.asarray(depth, dtype=float).copy()
    if not sensor.noise:
        return depth
    rng = np.random.default_rng([11, int(seed)])
    valid = depth > 0
    z = depth[valid]
    z = z + rng.normal(size=z.shape) * sensor.axial_sigma(z)
    step = sensor.quant_k * z**2
    z = np.round(z / step) * step
    depth[valid] = z
    angle = np.rad2deg(np.arccos(np.clip(cos_incidence, 0.0, 1.0)))
    ramp = np.clip((angle - sensor.grazing_start_deg) / (sensor.grazing_deg - sensor.grazing_start_deg), 0.0, 1.0)
    drop = (rng.random(depth.shape) < ramp) | (rng.random(depth.shape) < sensor.dropout)
    depth[drop] = 0.0
    return depth
