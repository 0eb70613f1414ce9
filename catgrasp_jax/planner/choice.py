"""Stage 5 of the planner: which candidate a plan takes, by which rule, and whether it is refused."""

from __future__ import annotations

import numpy as np

from catgrasp_jax.perception.membership import membership_score
from catgrasp_jax.perception.registration import Fit
from catgrasp_jax.planner.candidates import Candidate
from catgrasp_jax.planner.config import PlannerConfig

__all__ = ["RULES", "STATUSES", "choose", "membership", "membership_refusal", "verdict"]

RULES = (
    "objective among stable",
    "most stable (none passed the threshold)",
    "most stable (all rejected)",
    "objective (not validated)",
)

#: ``Plan.status`` values.
STATUSES = ("ok", "refused")


def choose(candidates: list[Candidate], config: PlannerConfig) -> tuple[int, str]:
    """Index of the chosen candidate and the rule that chose it (``RULES``): the highest objective
    among the unrejected ones whose expected stability is at least ``stability_threshold``; when none
    passes, the most stable unrejected one; when every candidate is rejected, the most stable of all.
    Unvalidated (``config.validate`` off): the highest objective among the unrejected ones."""
    logf = np.array([c.log_objective for c in candidates])
    if not config.validate:
        ok = [k for k, c in enumerate(candidates) if not c.rejected]
        pool = ok or list(range(len(candidates)))
        return int(max(pool, key=lambda k: logf[k])), RULES[3]
    stab = np.array([c.stability for c in candidates])
    free = [k for k, c in enumerate(candidates) if not c.rejected]
    passing = [k for k in free if stab[k] >= config.stability_threshold]
    if passing:
        return int(max(passing, key=lambda k: logf[k])), RULES[0]
    pool, rule = (free, RULES[1]) if free else (list(range(len(candidates))), RULES[2])
    return int(max(pool, key=lambda k: (stab[k], logf[k]))), rule


def verdict(chosen: Candidate, rule: str, config: PlannerConfig) -> tuple[str, str]:
    """``Plan.status`` and ``Plan.reason`` of the chosen candidate picked by ``rule``."""
    if rule in (RULES[0], RULES[3]) and not chosen.rejected:
        return STATUSES[0], ""
    if chosen.rejected:
        return STATUSES[1], f"nothing collision-free and reachable: the best candidate {chosen.rejected}"
    return STATUSES[1], (
        f"nothing stable and collision-free: the most stable candidate's expected stability is "
        f"{chosen.stability:.2f} (< {config.stability_threshold:g})"
    )


def membership(fits: list[Fit]) -> float:
    """A cloud's membership score from its fits (``perception.membership.membership_score``; NaN when
    the fits lack the two-sided scores, e.g. fits made before they existed)."""
    return membership_score(np.array([f.explained for f in fits]), np.array([f.coverage for f in fits]))[0]


def membership_refusal(score: float, threshold: float, category: str, hints: list[str] | None = None) -> str:
    """The refusal reason of a cloud whose membership ``score`` is below ``threshold``; "" otherwise
    (a NaN score, from fits without two-sided scores, never refuses). ``hints``: what the cloud's
    coordinates say against the table frame (``perception.cloud_io.frame_hints``), named as the
    likelier causes when there are any."""
    if not score < threshold:
        return ""
    why = "; ".join(hints) if hints else f"not a {category}, or too partial a view to tell"
    return (
        f"no model fits: membership {score:.2f} < {threshold:.2f} (the shares of the cloud near the "
        f"best-fitting {category} model and of that model's visible surface near the cloud): {why}"
    )
