"""The paper's experiments reproduced in simulation (§4-6) and gradient vs simplex in the pipeline.

``run_experiment(name)`` runs one protocol of ``protocols`` and returns its result dict; ``catgrasp
experiment NAME`` runs it and writes ``report.write_report``'s JSON, markdown and PNG. Only this
package (and the benchmarks) hold the true test objects: they build the scenes, give the planner the
clouds, and score the final grasps on the truth.
"""

from __future__ import annotations

from catgrasp_jax.errors import CatgraspInputError

__all__ = ["EXPERIMENTS", "run_experiment"]

EXPERIMENTS = ("loo_mug", "loo_bottle", "tools", "placements", "solvers", "novel_mug", "novel_bottle")


def run_experiment(
    name: str, quick: bool = False, seed: int = 0, progress: bool = True, hand: str | None = None
) -> dict:
    """Run experiment ``name`` (one of ``EXPERIMENTS``) with the default models of ``hand`` (a
    registered hand with shipped models, ``data.SHIPPED_HANDS``; default the Barrett). The result names
    it (``result["hand"]``); ``report.write_report`` names another hand's files for it
    (``leave_one_out_mug_franka.json``), so that they stand beside the Barrett's."""
    from catgrasp_jax.experiments import protocols

    if name == "loo_mug":
        result = protocols.leave_one_out("mug", quick, seed, progress, hand=hand)
    elif name == "loo_bottle":
        result = protocols.leave_one_out("bottle", quick, seed, progress, hand=hand)
    elif name == "tools":
        result = protocols.tool_transfer(quick, seed, hand=hand)
    elif name == "placements":
        result = protocols.placements(quick, seed, progress, hand=hand)
    elif name in ("novel_mug", "novel_bottle"):
        result = protocols.novel_families(name.split("_", 1)[1], quick=quick, seed=seed, progress=progress, hand=hand)
    elif name == "solvers":
        result = protocols.solver_comparison(quick, seed, hand=hand)
    else:
        raise CatgraspInputError(f"unknown experiment {name!r}; choose one of {', '.join(EXPERIMENTS)} or 'all'")
    return result
