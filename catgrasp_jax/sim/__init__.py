"""Grasp simulation: setup assembly, the grasp trial (MJX batched and C MuJoCo reference), epsilon quality.

Import the back ends from their modules (``catgrasp_jax.sim.mujoco_backend``,
``catgrasp_jax.sim.mjx_backend``) or use ``run_trials(..., backend="auto")``.
"""

from catgrasp_jax.sim.api import available_backends, resolve_backend, run_trials

__all__ = ["available_backends", "resolve_backend", "run_trials"]
