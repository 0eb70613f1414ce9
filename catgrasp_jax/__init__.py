"""catgrasp-jax: category-based task-specific grasp planning in JAX.

Implements Nikandrova & Kyrki, "Category-based task specific grasping",
Robotics and Autonomous Systems 70 (2015) 25-35, with gradient solvers and
batched physics.  Units everywhere: metres, radians, kilograms, seconds.

The top level stays light (no MuJoCo or open3d import), so the optimiser
runs on machines that have only JAX.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("catgrasp-jax")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.1.0"

__all__ = ["__version__"]
