"""Stage 5 of the planner: which candidate a plan takes, by which rule, and whether it is refused."""

from __future__ import annotations

import numpy as np

from catgrasp_jax.perception.membership import membership_score
from catgrasp_jax.perception.registration import Fit
from catgrasp_jax.planner.candidates import Candidate
from catgrasp_jax.planner.config import PlannerConfig
from catgrasp_jax.training.store import CategoryModel

__all__ = [
    "RULES",
    "STATUSES",
    "choose",
    "membership",
    "membership_evidence",
    "membership_refusal",
    "membership_warning",
    "verdict",
    "viewpoint_hint",
]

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


def membership_evidence(fits: list[Fit], cloud: np.ndarray, model: CategoryModel) -> str:
    """What failed in a low membership score, in words: which of the best model's two shares is the low
    one (``perception.membership``: the cloud near the model, or the model's visible surface in the
    cloud), and the cloud's size against the training objects' where it is outside their range."""
    explained = np.array([f.explained for f in fits], dtype=float)
    cover = np.array([f.coverage for f in fits], dtype=float)
    _, best = membership_score(explained, cover)
    if best < 0:
        return ""
    name = model.objects[best].name
    if explained[best] <= cover[best]:
        failed = (
            f"only {explained[best]:.0%} of the cloud lies near the best-fitting model ({name}): the cloud holds "
            "more than such an object"
        )
    else:
        failed = (
            f"only {cover[best]:.0%} of the surface the camera would see of the best-fitting model ({name}) is in "
            "the cloud: the cloud is smaller, or that side of the object is missing"
        )
    pts = np.asarray(cloud, dtype=float)
    size = float(np.ptp(pts[:, 2])), float(np.max(np.ptp(pts[:, :2], axis=0)))
    heights = [float(o.mesh.extents[2]) for o in model.objects]
    widths = [float(np.max(o.mesh.extents[:2])) for o in model.objects]
    for what, got, span in (("tall", size[0], heights), ("wide", size[1], widths)):
        # wider or taller than every object, or much less tall (a partial view may show less width)
        if got > 1.25 * max(span) or (what == "tall" and got < 0.6 * min(span)):
            lo, hi = 100 * min(span), 100 * max(span)
            failed += f"; it is {100 * got:.0f} cm {what}, the training objects {lo:.0f}-{hi:.0f} cm"
    return failed


def viewpoint_hint(fits: list[Fit], threshold: float) -> str:
    """A hint when the cloud fails the membership test from the camera position given but passes it
    seen from another side (``Fit.blind_coverage``): the position is likelier wrong than the object."""
    blind = [min(f.explained, f.blind_coverage) for f in fits if np.isfinite(f.blind_coverage)]
    if not blind or max(blind) < threshold:
        return ""
    return (
        f"seen from another side the cloud fits (membership {max(blind):.2f} without the camera position): is the "
        "camera position right (the cloud's table frame, metres), or is this another object seen from its best side?"
    )


def membership_refusal(
    score: float, threshold: float, category: str, hints: list[str] | None = None, evidence: str = ""
) -> str:
    """The refusal reason of a cloud whose membership ``score`` is below ``threshold``; "" otherwise
    (a NaN score, from fits without two-sided scores, never refuses). ``evidence``: what failed
    (``membership_evidence``). ``hints``: what the cloud's coordinates say against the table frame
    (``perception.cloud_io.frame_hints``), named as the likelier causes when there are any."""
    if not score < threshold:
        return ""
    why = "; ".join(hints) if hints else f"not a {category}, or too partial a view to tell"
    lead = f"no model fits: membership {score:.2f} < {threshold:.2f}"
    if evidence:
        return f"{lead}: {evidence}; {why}"
    return (
        f"{lead} (the shares of the cloud near the best-fitting {category} model and of that model's visible "
        f"surface near the cloud): {why}"
    )


def membership_warning(
    score: float, threshold: float, category: str, hints: list[str] | None = None, evidence: str = ""
) -> str:
    """The warning of a plan returned although its cloud's membership ``score`` is below ``threshold``
    (within ``PlannerConfig.membership_band``): what failed and the likelier causes, as a refusal's."""
    why = "; ".join(hints) if hints else f"a {category} unlike the training objects, or a partial view"
    detail = f": {evidence}" if evidence else ""
    return (
        f"weak fit, planned anyway: membership {score:.2f} is below {threshold:.2f} but within the band; the "
        f"expected success is lowered for it{detail}; {why}"
    )
