"""The names users choose among, defined once (no heavy imports: the CLI's parser reads them).

``DENSITIES``: the densities of Eq. (5a), (5b) and (5c) (``objective``); ``SOLVERS``: jaxopt L-BFGS
(default), optax L-BFGS, optax Adam ascent, scipy Nelder-Mead (``optimize``); ``BACKENDS``: the grasp
trial's back ends (``sim.api``: MJX-JAX, C MuJoCo, MJX-Warp).
"""

__all__ = ["BACKENDS", "DENSITIES", "SOLVERS"]

DENSITIES = ("gaussian", "gaussian_r", "laplace")
SOLVERS = ("lbfgs", "optax_lbfgs", "adam", "nelder_mead")
BACKENDS = ("auto", "mjx", "mujoco", "warp")
