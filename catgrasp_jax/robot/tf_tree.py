"""A tree of timed transforms between named frames, as ROS's tf2 keeps them, without ROS.

Each record is one ``geometry_msgs/TransformStamped``: the pose of ``child`` in ``parent`` at a time
(it maps child-frame points into the parent frame), static (``/tf_static``: for all times) or
dynamic (``/tf``: a sample of a moving frame). Every frame has at most one parent, so the frames form
a forest; ``lookup(target, source, stamp)`` composes the edges on the path between the two frames
(up from ``source`` to the common ancestor, down to ``target``), each dynamic edge interpolated at
``stamp`` between its two nearest samples (translation linearly, rotation by slerp), as tf2 does. A
stamp outside a dynamic edge's samples is not extrapolated: the lookup fails and names the edge and
its time range.
"""

from __future__ import annotations

from bisect import bisect_left
from dataclasses import dataclass, field

import numpy as np

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import quaternion_to_matrix

__all__ = ["TransformTree", "slerp"]


def slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """The unit quaternion [x, y, z, w] a share ``t`` in [0, 1] of the way from ``q0`` to ``q1`` along
    the shorter arc."""
    q0 = np.asarray(q0, dtype=np.float64) / np.linalg.norm(q0)
    q1 = np.asarray(q1, dtype=np.float64) / np.linalg.norm(q1)
    dot = float(q0 @ q1)
    if dot < 0.0:  # q and -q are one rotation: take the shorter way
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly equal: the chord is the arc
        q = q0 + t * (q1 - q0)
        return q / np.linalg.norm(q)
    angle = np.arccos(dot)
    return (np.sin((1.0 - t) * angle) * q0 + np.sin(t * angle) * q1) / np.sin(angle)


def _matrix(translation: np.ndarray, quaternion: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = np.asarray(quaternion_to_matrix(np.asarray(quaternion, dtype=np.float64), np))
    out[:3, 3] = translation
    return out


@dataclass
class _Edge:
    parent: str
    static: bool
    stamps: list[int] = field(default_factory=list)  # ns, sorted
    translations: list[np.ndarray] = field(default_factory=list)
    rotations: list[np.ndarray] = field(default_factory=list)


class TransformTree:
    """Timed transforms between frames (module docstring). Stamps are integers in nanoseconds."""

    def __init__(self) -> None:
        self._edges: dict[str, _Edge] = {}  # child -> its edge to the parent

    def add(
        self, parent: str, child: str, stamp: int, translation: np.ndarray, rotation: np.ndarray, static: bool = False
    ) -> None:
        """Record the pose of ``child`` in ``parent`` at ``stamp`` [ns]: ``translation`` (3,) [m] and
        ``rotation`` (4,) [x, y, z, w]; ``static`` for all times (a later static record replaces it)."""
        parent, child = str(parent).lstrip("/"), str(child).lstrip("/")
        if not parent or not child or parent == child:
            raise CatgraspInputError(f"a transform needs two different frames, got {parent!r} -> {child!r}")
        t = np.asarray(translation, dtype=np.float64).reshape(3)
        q = np.asarray(rotation, dtype=np.float64).reshape(4)
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q)) and np.linalg.norm(q) > 1e-9):
            raise CatgraspInputError(f"the transform {parent} -> {child} at {stamp} ns is not finite or not a rotation")
        edge = self._edges.get(child)
        if edge is None or edge.parent != parent or edge.static != static:
            if edge is not None and edge.parent != parent:
                raise CatgraspInputError(
                    f"frame {child!r} has two parents in the TF data ({edge.parent!r} and {parent!r}); tf allows one"
                )
            edge = self._edges[child] = _Edge(parent, static)
        if static:
            edge.stamps, edge.translations, edge.rotations = [int(stamp)], [t], [q]
            return
        k = bisect_left(edge.stamps, int(stamp))
        if k < len(edge.stamps) and edge.stamps[k] == int(stamp):  # the same sample again: the later wins
            edge.translations[k], edge.rotations[k] = t, q
            return
        edge.stamps.insert(k, int(stamp))
        edge.translations.insert(k, t)
        edge.rotations.insert(k, q)

    @property
    def frames(self) -> list[str]:
        """Every frame named, sorted."""
        return sorted(set(self._edges) | {e.parent for e in self._edges.values()})

    def _chain(self, frame: str) -> list[str]:
        """``frame`` and its ancestors up to its root."""
        chain = [frame]
        while chain[-1] in self._edges:
            chain.append(self._edges[chain[-1]].parent)
            if len(chain) > len(self._edges) + 1:
                raise CatgraspInputError(f"the TF data has a loop through {frame!r}")
        return chain

    def root(self, frame: str) -> str:
        """The root of the tree ``frame`` is in."""
        return self._chain(self._known(frame))[-1]

    def _known(self, frame: str) -> str:
        frame = str(frame).lstrip("/")
        if frame not in self.frames:
            raise CatgraspInputError(
                f"frame {frame!r} is not in the TF data; its frames are {', '.join(self.frames) or 'none'}"
            )
        return frame

    def time_range(self, target: str, source: str) -> tuple[int, int]:
        """The stamps [ns] between which ``lookup(target, source, stamp)`` interpolates every edge on
        the path (the whole integer range when every edge on it is static)."""
        lo, hi = -(2**63), 2**63 - 1
        for child in self._path_edges(target, source):
            edge = self._edges[child]
            if not edge.static:
                lo, hi = max(lo, edge.stamps[0]), min(hi, edge.stamps[-1])
        return lo, hi

    def _path_edges(self, target: str, source: str) -> list[str]:
        target, source = self._known(target), self._known(source)
        up, down = self._chain(source), self._chain(target)
        if up[-1] != down[-1]:
            raise CatgraspInputError(
                f"no transform between {source!r} and {target!r}: they are in separate TF trees (roots "
                f"{up[-1]!r} and {down[-1]!r}); the frames are {', '.join(self.frames)}"
            )
        common = next(f for f in up if f in down)
        return up[: up.index(common)] + down[: down.index(common)]

    def _edge_at(self, child: str, stamp: int) -> np.ndarray:
        edge = self._edges[child]
        if edge.static:
            return _matrix(edge.translations[0], edge.rotations[0])
        if not edge.stamps[0] <= stamp <= edge.stamps[-1]:
            raise CatgraspInputError(
                f"the transform {edge.parent} -> {child} is known from {edge.stamps[0] * 1e-9:.3f} s to "
                f"{edge.stamps[-1] * 1e-9:.3f} s, not at {stamp * 1e-9:.3f} s (tf does not extrapolate)"
            )
        k = bisect_left(edge.stamps, stamp)
        if edge.stamps[k] == stamp:
            return _matrix(edge.translations[k], edge.rotations[k])
        t0, t1 = edge.stamps[k - 1], edge.stamps[k]
        share = (stamp - t0) / (t1 - t0)
        translation = (1.0 - share) * edge.translations[k - 1] + share * edge.translations[k]
        return _matrix(translation, slerp(edge.rotations[k - 1], edge.rotations[k], share))

    def lookup(self, target: str, source: str, stamp: int) -> np.ndarray:
        """(4, 4): ``source``-frame points -> ``target`` frame at ``stamp`` [ns] (module docstring)."""
        target, source = self._known(target), self._known(source)
        self._path_edges(target, source)  # one tree, or the error that says not
        up, down = self._chain(source), self._chain(target)
        common = next(f for f in up if f in down)
        to_common = np.eye(4)
        for child in up[: up.index(common)]:  # source -> ... -> common
            to_common = self._edge_at(child, stamp) @ to_common
        target_to_common = np.eye(4)
        for child in down[: down.index(common)]:
            target_to_common = self._edge_at(child, stamp) @ target_to_common
        rot, pos = target_to_common[:3, :3], target_to_common[:3, 3]
        common_to_target = np.eye(4)
        common_to_target[:3, :3] = rot.T
        common_to_target[:3, 3] = -rot.T @ pos
        return common_to_target @ to_common
