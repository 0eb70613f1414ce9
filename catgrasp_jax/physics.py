"""The physics of a grasp trial as data: one ``PhysicsConfig``, recorded with every category model.

A model's demonstrations are stable grasps *in the physics they were found in*, so the model keeps
that physics (``CategoryModel.physics``, ``model.json``'s ``"physics"``) and every scene built for it
(``sim.category.simulated``, the experiments' scoring) uses it. The settings and why each has its
value are in ``sim.setup``'s docstring; this module holds only the record, below both ``sim`` and
``training``, with no MuJoCo import.

Friction has one source: ``hand_friction`` None (the default) is the hand's own pad friction
(``hand.base.Hand.pad_friction``); the contact pairs are simulated with it and the epsilon's friction
cones (``sim.quality``) are built with it, so epsilon judges the contact the simulation holds.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass

from catgrasp_jax.errors import CatgraspInputError

__all__ = ["PhysicsConfig", "describe_physics", "physics_from_json", "physics_to_json"]


@dataclass(frozen=True)
class PhysicsConfig:
    """Solver and contact settings of the grasp setup (``sim.setup``'s docstring gives the reasons).

    Attributes:
      timestep [s], iterations / ls_iterations (Newton), impratio: the solver.
      hand_friction: hand-object friction; None: the hand's pad friction (``Hand.pad_friction``).
      table_friction: object-table and hand-table friction.
      hand_condim, torsional_friction [m], hand_solref, hand_solimp: the hand-object contacts (a hand's
        ``soft_pads`` overrides the first two).
      max_geom_pairs, max_contact_points: what MJX allocates per trial.
      table_size [m]; table_z: the table plane's height [m] (None: ``sim.setup.table_height``).
    """

    timestep: float = 0.002
    iterations: int = 10
    ls_iterations: int = 10
    hand_friction: float | None = None
    table_friction: float = 0.5
    impratio: float = 10.0
    hand_condim: int = 3  # condim 4 (torsional friction) measured: no gain (sim.setup's docstring)
    torsional_friction: float = 0.005
    hand_solref: tuple[float, float] = (0.005, 1.0)
    hand_solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    max_geom_pairs: int = 64
    max_contact_points: int = 48
    table_size: float = 1.0
    table_z: float | None = None


def describe_physics(physics: PhysicsConfig = PhysicsConfig()) -> str:
    """The settings that move a trial's verdict, in one line (``model.info["physics"]``)."""
    return (
        f"timestep {physics.timestep:g} s, Newton {physics.iterations} iterations, "
        f"{physics.ls_iterations} line-search, impratio {physics.impratio:g}"
    )


def physics_to_json(physics: PhysicsConfig) -> dict:
    """Every field of ``physics`` as JSON values (tuples as lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(physics).items()}


_DESCRIPTION = re.compile(
    r"timestep (?P<timestep>[0-9.eE+-]+) s, Newton (?P<iterations>\d+) iterations, "
    r"(?P<ls_iterations>\d+) line-search, impratio (?P<impratio>[0-9.eE+-]+)"
)


def physics_from_json(record: dict | None, description: str | None = None) -> PhysicsConfig:
    """``physics_to_json``'s record back; a store without one (written before physics was recorded)
    gets the defaults with the settings its one-line ``description`` names (``describe_physics``).

    Raises:
      CatgraspInputError: an unknown field, a value of the wrong kind, or a description that is not
        ``describe_physics``'s.
    """
    if record is None:
        if description is None:
            return PhysicsConfig()
        match = _DESCRIPTION.fullmatch(description.strip())
        if match is None:
            raise CatgraspInputError(f"unreadable physics description {description!r}")
        g = match.groupdict()
        return PhysicsConfig(
            timestep=float(g["timestep"]),
            iterations=int(g["iterations"]),
            ls_iterations=int(g["ls_iterations"]),
            impratio=float(g["impratio"]),
        )
    if not isinstance(record, dict):
        raise CatgraspInputError(f"physics must be an object of settings, got {type(record).__name__}")
    fields = {f.name: f for f in dataclasses.fields(PhysicsConfig)}
    if unknown := sorted(set(record) - set(fields)):
        raise CatgraspInputError(f"unknown physics settings {unknown}; known: {sorted(fields)}")
    default = PhysicsConfig()
    values = {}
    for name, value in record.items():
        try:
            values[name] = _setting(value, getattr(default, name))
        except (TypeError, ValueError):
            raise CatgraspInputError(f"physics setting {name!r} has an invalid value {value!r}") from None
    return PhysicsConfig(**values)


def _setting(value, default):
    """``value`` as the kind of ``default``: a tuple of as many numbers, an integer, a number, or None
    where the default is None (an optional setting). ``ValueError`` for anything else."""
    if isinstance(default, tuple):
        out = tuple(float(_number(x)) for x in value)
        if len(out) != len(default):
            raise ValueError
        return out
    if value is None and default is None:
        return None
    number = _number(value)
    if isinstance(default, int):
        if number != int(number):
            raise ValueError
        return int(number)
    return float(number)


def _number(value) -> float | int:
    """A JSON number (not a bool, a string or None), else ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError
    return value
