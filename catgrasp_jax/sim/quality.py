"""Ferrari-Canny epsilon quality, as GraspIt! computes it, batched in JAX, with a SciPy qhull reference.

Grasp wrench space (L1): for every contact c with unit inward normal n_c (the direction the hand
pushes the object), tangents t1, t2 and friction coefficient mu, the friction cone is replaced by
``m = 8`` edges with unit normal force

    f_cj = n_c + mu (cos(2 pi j / m) t1 + sin(2 pi j / m) t2),        j = 0 .. m-1

and each edge gives the wrench w_cj = [f_cj, (p_c - com) x f_cj / rho], rho = the object's largest
centre-of-mass-to-surface distance (GraspIt's torque scale). GWS = conv{w_cj}. Epsilon is the radius
of the largest ball about the origin inside the GWS, i.e. the distance from the origin to the nearest
facet; -1 where the origin is not strictly inside (no force closure) or there are fewer than two
contacts.

Friction: mu is the setup's hand-object friction (``TrialSetup.hand_friction``: the hand's pad friction,
1.0 for every hand here, unless the physics sets another); ``sim.run_trials`` puts it in
``QualityOptions.friction``, so the epsilon judges the same contact the simulation holds.

JAX path (no convex hull in JAX): epsilon = min over unit u of the support function
h(u) = max_cj u . w_cj, because the ball of radius r fits inside iff h(u) >= r for every u, and each
facet's normal is a local minimiser of h on the sphere. ``epsilon_quality`` minimises a smoothed h
(temperature-annealed log-sum-exp) from many fixed start directions, then snaps each result to the
exact facet through its active wrenches (a 6x6 least-squares solve, accepted only if the hyperplane
supports every wrench). Every value it can return is the distance of a real supporting hyperplane or
h(u) at a unit u, so it never underestimates; it overestimates where no start converges onto the
nearest facet. The tests compare it with qhull (``epsilon_qhull``) on random and simulated contacts.

Small epsilons (thin wrench spaces: the tools' handle grasps, 0.002-0.05) are where that happens:
there the origin sits close to one small facet, the smoothing (log-sum-exp at its final temperature)
blurs the facets around it, and the 192 descents end at 157-185 distinct values, not on facets. On
124 simulated sets with closure the search came out a median 10 % above qhull below 0.02 (up to 1.5x
on the tool demonstrations, 10.9x on one near-degenerate 0.0005 set), up to 8 % above at 0.02-0.05,
and within 4.4 % above 0.05 (the mug and bottle demonstrations within 0.5 %, one at 3.5 %). So both
back ends finish on the host: ``exact_small_epsilon`` replaces every search value in
(0, ``exact_below``) (default 0.1, twice the last reliable value, so that a 1.5x overestimate of a
true 0.05-0.07 is still caught) by qhull's exact float64 value. qhull costs 5-20 ms a set of 5-12
contacts on one core (about 90 ms at 20 contacts), paid only on those sets, in a thread pool (qhull
releases the GIL). ``exact_below=0`` keeps the pure JAX values (for a jitted pipeline that must not
leave the device).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "EPSILON_FRICTION",
    "QualityOptions",
    "epsilon_qhull",
    "epsilon_quality",
    "exact_small_epsilon",
    "tangent_frame",
    "wrenches",
]

EPSILON_FRICTION = 1.0


class QualityOptions(NamedTuple):
    """Settings of the JAX epsilon search (hashable, static under jit).

    ``exact_below``: search values in (0, exact_below) are replaced on the host by qhull's exact
    value (``exact_small_epsilon``; 0 turns that off). ``friction``: the cones' mu (``mu``).
    """

    edges: int = 8
    starts: int = 192
    iterations: int = 120
    seed: int = 0
    exact_below: float = 0.1
    #: The cones' friction coefficient; None: ``EPSILON_FRICTION`` (a trial sets its setup's).
    friction: float | None = None

    @property
    def mu(self) -> float:
        """The friction coefficient the cone edges are built with."""
        return EPSILON_FRICTION if self.friction is None else float(self.friction)


def tangent_frame(normal: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Two unit tangents (..., 3) orthogonal to the unit ``normal`` (..., 3) and to each other."""
    helper = jnp.where(jnp.abs(normal[..., :1]) < 0.9, jnp.array([1.0, 0.0, 0.0]), jnp.array([0.0, 1.0, 0.0]))
    t1 = jnp.cross(normal, helper)
    t1 = t1 / jnp.linalg.norm(t1, axis=-1, keepdims=True)
    t2 = jnp.cross(normal, t1)
    return t1, t2


def wrenches(
    pos: jax.Array, normal: jax.Array, com: jax.Array, max_radius: float | jax.Array, mu: float, edges: int = 8
) -> jax.Array:
    """Friction-edge wrenches (K * edges, 6) of K contacts (pos, inward normal: (K, 3), metres)."""
    normal = normal / jnp.maximum(jnp.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
    t1, t2 = tangent_frame(normal)
    angle = 2.0 * jnp.pi * jnp.arange(edges) / edges
    f = normal[:, None, :] + mu * (
        jnp.cos(angle)[None, :, None] * t1[:, None, :] + jnp.sin(angle)[None, :, None] * t2[:, None, :]
    )
    r = (pos - com)[:, None, :]
    torque = jnp.cross(jnp.broadcast_to(r, f.shape), f) / max_radius
    return jnp.concatenate([f, torque], axis=-1).reshape(-1, 6)


def _start_directions(starts: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(max(starts - 12, 0), 6))
    axes = np.concatenate([np.eye(6), -np.eye(6)])
    u = np.concatenate([axes, u])[:starts]
    return (u / np.linalg.norm(u, axis=1, keepdims=True)).astype(np.float32)


def _epsilon_from_wrenches(w: jax.Array, valid: jax.Array, options: QualityOptions) -> jax.Array:
    """min over unit u of max over valid w of u . w, searched as described in the module docstring."""
    scale = jnp.maximum(jnp.max(jnp.where(valid[:, None], jnp.abs(w), 0.0)), 1e-6)
    ws = w / scale
    neg = jnp.asarray(-1e9, ws.dtype)

    def support(u):  # (S, 6) -> (S,)
        return jnp.max(jnp.where(valid[None, :], u @ ws.T, neg), axis=1)

    def step(i, u):
        frac = i / options.iterations
        tau = 0.05 * (1e-3 / 0.05) ** frac
        lr = 0.2 * (0.01 / 0.2) ** frac
        vals = jnp.where(valid[None, :], u @ ws.T, neg)
        weights = jax.nn.softmax(vals / tau, axis=1)
        grad = weights @ ws
        grad = grad - jnp.sum(grad * u, axis=1, keepdims=True) * u
        u = u - lr * grad
        return u / jnp.linalg.norm(u, axis=1, keepdims=True)

    u0 = jnp.asarray(_start_directions(options.starts, options.seed), ws.dtype)
    u = jax.lax.fori_loop(0, options.iterations, step, u0)
    h = support(u)

    # Snap every direction to the hyperplane through its six highest wrenches: [W_A, -1] [n; d] = 0,
    # |n| = 1 (the null vector of a 6x7 matrix), kept only if it supports every wrench.
    vals = jnp.where(valid[None, :], u @ ws.T, neg)
    _, top = jax.lax.top_k(vals, 6)
    pts = ws[top]  # (S, 6, 6)
    mat = jnp.concatenate([pts, -jnp.ones(pts.shape[:2] + (1,), ws.dtype)], axis=-1)
    _, _, vt = jnp.linalg.svd(mat, full_matrices=True)
    nd = vt[:, -1, :]
    n_norm = jnp.linalg.norm(nd[:, :6], axis=1, keepdims=True)
    nd = nd / jnp.maximum(n_norm, 1e-12)
    nd = nd * jnp.sign(jnp.sum(nd[:, :6] * u, axis=1, keepdims=True) + 1e-12)
    n, d = nd[:, :6], nd[:, 6]
    proj = jnp.where(valid[None, :], n @ ws.T, neg)
    top_valid = jnp.all(jnp.take_along_axis(vals, top, axis=1) > neg / 2, axis=1)
    supports = (jnp.max(proj, axis=1) <= d + 1e-5) & top_valid & (n_norm[:, 0] > 1e-6)
    facet = jnp.where(supports, d, jnp.inf)
    eps = jnp.minimum(jnp.min(h), jnp.min(facet))
    # A wrench set that does not span R^6 has the origin on its boundary at best (qhull calls it flat).
    vw = jnp.where(valid[:, None], ws, 0.0)
    spans = jnp.linalg.eigvalsh(vw.T @ vw)[0] > 1e-6 * jnp.maximum(jnp.sum(valid), 1)
    return jnp.where(spans, eps, 0.0) * scale


def epsilon_quality(
    pos: jax.Array,
    normal: jax.Array,
    mask: jax.Array,
    com: jax.Array,
    max_radius: float | jax.Array,
    mu: float | None = None,
    options: QualityOptions = QualityOptions(),
) -> jax.Array:
    """Epsilon quality of one contact set; vmap it for batches.

    Args:
      pos: (K, 3) contact points [m], world frame. normal: (K, 3) unit normals pointing into the
        object. mask: (K,) which of the K slots are real contacts. com: (3,) object centre of mass [m].
      max_radius: torque scale rho [m]. mu: friction coefficient of the cone edges (default
        ``options.mu``).

    Returns:
      Scalar epsilon (dimensionless: unit normal forces, torques divided by rho); -1 without force
      closure or with fewer than two contacts.
    """
    w = wrenches(pos, normal, com, max_radius, options.mu if mu is None else mu, options.edges)
    valid = jnp.repeat(mask, options.edges)
    eps = _epsilon_from_wrenches(w, valid, options)
    ok = (jnp.sum(mask) >= 2) & (eps > 1e-5)
    return jnp.where(ok, eps, -1.0)


def epsilon_qhull(
    pos: np.ndarray,
    normal: np.ndarray,
    com: np.ndarray,
    max_radius: float,
    mu: float = EPSILON_FRICTION,
    edges: int = 8,
) -> float:
    """Reference epsilon from SciPy's qhull, float64 (the same wrenches as ``epsilon_quality``)."""
    from scipy.spatial import ConvexHull, QhullError

    pos, normal = np.asarray(pos, dtype=np.float64), np.asarray(normal, dtype=np.float64)
    if len(pos) < 2:
        return -1.0
    w = _wrenches_np(pos, normal, np.asarray(com, dtype=np.float64), float(max_radius), mu, edges)
    try:
        hull = ConvexHull(w)
    except QhullError:
        return -1.0  # flat wrench set: the origin cannot be strictly inside
    offsets = -hull.equations[:, -1]  # unit normals; inside: n.x + c <= 0, so the origin's distance is -c
    eps = float(np.min(offsets))
    return eps if eps > 1e-9 else -1.0


def exact_small_epsilon(
    epsilon: np.ndarray,
    pos: np.ndarray,
    normal: np.ndarray,
    mask: np.ndarray,
    com: np.ndarray,
    max_radius: float | np.ndarray,
    options: QualityOptions = QualityOptions(),
    mu: float | None = None,
    threads: int | None = None,
) -> np.ndarray:
    """The search's epsilons (N,) with every value in (0, ``options.exact_below``) replaced by qhull's.

    Args:
      epsilon: (N,) values of ``epsilon_quality`` on the same sets. pos, normal: (N, K, 3) contact
        points [m] and inward unit normals; mask: (N, K) real contacts; com: (N, 3) [m];
        max_radius: torque scale rho [m], scalar or (N,). mu: the cones' friction (default ``options.mu``).
      threads: qhull calls run in a thread pool of this size (default: up to 8, the cores there are).

    Returns:
      (N,) float32: exact where replaced (-1 where qhull finds no strictly interior origin, or a
      value below the search's 1e-5 floor), the search's value elsewhere.
    """
    eps = np.array(epsilon, dtype=np.float32, copy=True)
    todo = np.flatnonzero((eps > 0) & (eps < options.exact_below))
    if len(todo) == 0:
        return eps
    pos, normal, mask = np.asarray(pos), np.asarray(normal), np.asarray(mask, dtype=bool)
    com = np.broadcast_to(np.asarray(com, dtype=np.float64), (len(eps), 3))
    rho = np.broadcast_to(np.asarray(max_radius, dtype=np.float64), (len(eps),))
    mu = options.mu if mu is None else mu

    def one(i: int) -> float:
        m = mask[i]
        return epsilon_qhull(pos[i][m], normal[i][m], com[i], float(rho[i]), mu=mu, edges=options.edges)

    workers = threads or min(8, os.cpu_count() or 1, len(todo))
    if workers <= 1:
        exact = [one(i) for i in todo]
    else:
        with ThreadPoolExecutor(workers) as pool:
            exact = list(pool.map(one, todo))
    exact = np.asarray(exact, dtype=np.float64)
    eps[todo] = np.where(exact > 1e-5, exact, -1.0).astype(np.float32)
    return eps


def _wrenches_np(pos, normal, com, max_radius, mu, edges):
    normal = normal / np.linalg.norm(normal, axis=1, keepdims=True)
    helper = np.where(np.abs(normal[:, :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    t1 = np.cross(normal, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(normal, t1)
    angle = 2.0 * np.pi * np.arange(edges) / edges
    f = normal[:, None] + mu * (np.cos(angle)[None, :, None] * t1[:, None] + np.sin(angle)[None, :, None] * t2[:, None])
    torque = np.cross(np.broadcast_to((pos - com)[:, None], f.shape), f) / max_radius
    return np.concatenate([f, torque], axis=-1).reshape(-1, 6)
