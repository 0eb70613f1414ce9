"""Pictures of the objective: 2-D slices of ``log f`` through a pose, with optima and paths.

The pose space is 6-D; a slice varies two coordinates (e.g. x and y, or x
and αz) around a centre pose and holds the other four fixed.  The grid is
evaluated in one ``jit(vmap)`` call.  Units: metres and radians inside;
the plots label positions in millimetres and angles in degrees.  No display
is needed: without one, matplotlib draws with its Agg backend.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike
from matplotlib.axes import Axes

from catgrasp_jax.objective import ObjectiveConfig, Scene, log_objective

__all__ = ["DOF_NAMES", "landscape_slice", "plot_slice", "dof_to_display"]

DOF_NAMES = ("x", "y", "z", "αx", "αy", "αz")
_DISPLAY_UNIT = ("mm", "mm", "mm", "°", "°", "°")


def dof_to_display(values: ArrayLike, dof: int) -> np.ndarray:
    """Metres -> millimetres for positions, radians -> degrees for angles."""
    values = np.asarray(values, float)
    return values * 1000.0 if dof < 3 else np.rad2deg(values)


@jax.jit
def _grid_values(poses: Array, scene: Scene, config: ObjectiveConfig, task: Array) -> Array:
    return jax.vmap(lambda x: log_objective(x, scene, config, task))(poses)


def landscape_slice(
    scene: Scene,
    config: ObjectiveConfig,
    task: int,
    center: ArrayLike,
    dims: tuple[int, int] = (0, 1),
    half_width: tuple[float, float] = (0.06, 0.06),
    resolution: int = 81,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``log f`` on a ``resolution²`` grid through ``center``.

    Args:
      scene: one (unbatched) scene.
      config: the density and weights.
      task: integer task label.
      center: ``(6,)`` pose the slice passes through (m, rad).
      dims: the two pose coordinates that vary (0-2 positions, 3-5 angles).
      half_width: half extent of the slice per varying coordinate (m or rad).
      resolution: grid points per axis.

    Returns:
      ``(a, b, values)``: the two coordinate vectors ``(R,)`` (m or rad) and
      ``values (R, R)`` indexed ``[b, a]`` (ready for ``contourf(a, b, v)``).
    """
    center = np.asarray(center, float)
    a = center[dims[0]] + np.linspace(-half_width[0], half_width[0], resolution)
    b = center[dims[1]] + np.linspace(-half_width[1], half_width[1], resolution)
    aa, bb = np.meshgrid(a, b)
    poses = np.broadcast_to(center, aa.shape + (6,)).copy()
    poses[..., dims[0]] = aa
    poses[..., dims[1]] = bb
    values = _grid_values(jnp.asarray(poses.reshape(-1, 6), jnp.float32), scene, config, jnp.asarray(task))
    return a, b, np.asarray(values).reshape(aa.shape)


def plot_slice(
    ax: Axes,
    a: np.ndarray,
    b: np.ndarray,
    values: np.ndarray,
    dims: tuple[int, int] = (0, 1),
    components: ArrayLike | None = None,
    markers: Mapping[str, ArrayLike] | None = None,
    paths: Mapping[str, Sequence[ArrayLike]] | None = None,
    title: str = "",
    floor: float = 12.0,
) -> None:
    """Draw one slice: filled contours of ``log f``, components, optima and paths.

    Args:
      ax: matplotlib axes.
      a, b, values: from :func:`landscape_slice`.
      dims: the slice's coordinates (for labels and projections).
      components: ``(C, 6)`` component poses to project as dots.
      markers: label -> ``(6,)`` pose (e.g. each solver's optimum).
      paths: label -> list of ``(T, 6)`` iterate paths (one per start).
      title: axes title.
      floor: show ``log f`` down to ``max - floor`` (the rest is one colour).
    """
    top = float(np.nanmax(values))
    shown = np.maximum(values, top - floor)
    da, db = dof_to_display(a, dims[0]), dof_to_display(b, dims[1])
    mesh = ax.contourf(da, db, shown, levels=24, cmap="viridis")
    ax.contour(da, db, shown, levels=8, colors="k", linewidths=0.3, alpha=0.5)
    ax.figure.colorbar(mesh, ax=ax, fraction=0.046, pad=0.04, label="log f(X)")
    if components is not None:
        comp = np.asarray(components)
        ax.scatter(
            dof_to_display(comp[:, dims[0]], dims[0]),
            dof_to_display(comp[:, dims[1]], dims[1]),
            s=14,
            c="white",
            edgecolors="k",
            linewidths=0.5,
            label="components X_ik",
            zorder=3,
        )
    styles = ["*", "X", "P", "D", "s"]
    colors = ["red", "orange", "magenta", "cyan", "white"]
    for n, (label, path_list) in enumerate((paths or {}).items()):
        for p, path in enumerate(path_list):
            path = np.asarray(path)
            ax.plot(
                dof_to_display(path[:, dims[0]], dims[0]),
                dof_to_display(path[:, dims[1]], dims[1]),
                "-",
                color=colors[n % len(colors)],
                lw=0.9,
                alpha=0.8,
                label=f"{label} paths" if p == 0 else None,
            )
    for n, (label, pose) in enumerate((markers or {}).items()):
        pose = np.asarray(pose)
        ax.scatter(
            dof_to_display(pose[dims[0]], dims[0]),
            dof_to_display(pose[dims[1]], dims[1]),
            marker=styles[n % len(styles)],
            s=140,
            c=colors[n % len(colors)],
            edgecolors="k",
            linewidths=0.8,
            label=label,
            zorder=4,
        )
    ax.set_xlim(da[0], da[-1])
    ax.set_ylim(db[0], db[-1])
    ax.set_xlabel(f"{DOF_NAMES[dims[0]]} [{_DISPLAY_UNIT[dims[0]]}]")
    ax.set_ylabel(f"{DOF_NAMES[dims[1]]} [{_DISPLAY_UNIT[dims[1]]}]")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
