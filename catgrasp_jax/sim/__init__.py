"""Grasp simulation: setup assembly, the grasp trial (MJX batched and C MuJoCo reference), epsilon quality.

``run_trials(..., backend="auto")`` is the entry point: it checks the inputs once and runs them on
C MuJoCo (``sim.mujoco_backend``), MJX-JAX (``sim.mjx_backend``) or MJX-Warp (``sim.warp_backend``).
"""

from catgrasp_jax.sim.api import available_backends, resolve_backend, run_trials

__all__ = ["available_backends", "resolve_backend", "run_trials"]
