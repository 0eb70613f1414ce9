"""Stage 5 of the planner: which candidate a plan takes, by which rule, and whether it is refused."""

from __future__ import annotations

import numpy as np
import trimesh

from catgrasp_jax.category_model import CategoryModel
from catgrasp_jax.perception.membership import membership_score, side_roundness
from catgrasp_jax.perception.registration import Fit
from catgrasp_jax.planner.candidates import Candidate
from catgrasp_jax.planner.config import PlannerConfig

__all__ = [
    "RULES",
    "STATUSES",
    "choose",
    "membership",
    "membership_evidence",
    "membership_refusal",
    "membership_warning",
    "round_model",
    "shape_evidence",
    "shape_refusal",
    "size_evidence",
    "size_refusal",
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
    return membership_score(*_shares(fits))[0]


def _shares(fits: list[Fit]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The fits' explained shares, coverages and see-through shares (K,) each."""
    return tuple(np.array([getattr(f, k) for f in fits], dtype=float) for k in ("explained", "coverage", "see_through"))


def membership_evidence(fits: list[Fit], cloud: np.ndarray, model: CategoryModel) -> str:
    """What failed in a low membership score, in words: which of the best model's shares is the low
    one (``perception.membership``: the cloud near the model, the model's visible surface in the
    cloud, or the cloud seen through the model), and the cloud's size against the training objects'
    where it is outside their range (``size_evidence``)."""
    explained, cover, through = _shares(fits)
    _, best = membership_score(explained, cover, through)
    if best < 0:
        return ""
    name = model.objects[best].name
    seen = 1.0 - (0.0 if np.isnan(through[best]) else through[best])
    if seen < min(explained[best], cover[best]):
        failed = (
            f"{1.0 - seen:.0%} of the cloud lies behind the surface of the best-fitting model ({name}), where the "
            "camera cannot see through such an object: the object is open or hollow there, or another shape"
        )
    elif explained[best] <= cover[best]:
        failed = (
            f"only {explained[best]:.0%} of the cloud lies near the best-fitting model ({name}): the cloud holds "
            "more than such an object"
        )
    else:
        failed = (
            f"only {cover[best]:.0%} of the surface the camera would see of the best-fitting model ({name}) is in "
            "the cloud: the cloud is smaller, or that side of the object is missing"
        )
    size = size_evidence(cloud, model, short=True)
    return f"{failed}; {size}" if size else failed


#: ``size_evidence``: a cloud this many times taller or wider than every training object is larger
#: than the category's objects and refused (a partial view shows at most an object's extent, plus
#: noise). On ``bench_novel.py``'s families the largest in-category views are 1.15 (a wine bottle's
#: height) and 1.16 (a framing hammer's length) times the models' largest; a 13 cm jar is 1.24 times
#: the widest can.
OVERSIZE = 1.2


def size_evidence(cloud: np.ndarray, model: CategoryModel, short: bool = False) -> str:
    """The cloud's size against the training objects', in words, where it is larger than every one of
    them (``OVERSIZE`` times the tallest's height or the widest's width; extents between the 1st and
    99th percentile along the cloud's horizontal principal axes and the vertical, so that a few stray
    points do not count), or with ``short`` much less tall than the shortest (0.6 of its height: a
    hint, as a partial view may hide a part); "" otherwise."""
    pts = np.asarray(cloud, dtype=float)
    if len(pts) < 3:
        return ""
    flat = pts[:, :2] - pts[:, :2].mean(axis=0)
    axes = np.linalg.eigh(flat.T @ flat)[1]
    spans = np.percentile(np.c_[flat @ axes, pts[:, 2]], [1.0, 99.0], axis=0)
    spans = spans[1] - spans[0]
    size = float(spans[2]), float(np.max(spans[:2]))
    extents = [np.ptp(o.bounds, axis=0) for o in model.objects]
    heights = [float(e[2]) for e in extents]
    widths = [float(np.max(e[:2])) for e in extents]
    out = []
    for what, got, span in (("tall", size[0], heights), ("wide", size[1], widths)):
        if got > OVERSIZE * max(span) or (short and what == "tall" and got < 0.6 * min(span)):
            lo, hi = 100 * min(span), 100 * max(span)
            out.append(f"it is {100 * got:.0f} cm {what}, the training objects {lo:.0f}-{hi:.0f} cm")
    return "; ".join(out)


#: ``round_model``: a training object is round when circles fit its horizontal slices within this [m]
#: (``perception.membership.side_roundness`` of its surface; bottles and cans 0.02-0.05 mm, mugs
#: 2-6 mm: the handle and the inner wall, hammers 9-35 mm).
ROUND_OBJECT = 0.001
#: ``shape_evidence``: a cloud whose slices leave more than this many times its noise (at least
#: ``ROUND_NOISE_FLOOR``) off their circles is not round. On ``bench_novel.py``'s views the bottle and
#: can families leave 1.5-1.9 times, a tea box 5.3-13 times, other boxes and books 10-39.
ROUND_RATIO = 3.5
#: The least noise [m] the ratio divides by: a noise-free cloud sampled from a faceted mesh is still round.
ROUND_NOISE_FLOOR = 0.0005


def round_model(model: CategoryModel) -> bool:
    """Whether every training object of ``model`` is round in its horizontal slices (``ROUND_OBJECT``),
    as bottles and cans are: then ``shape_evidence`` judges a cloud's roundness. Cached in
    ``model.info["round"]`` (a model trained since the flag existed carries it)."""
    if "round" not in model.info:
        rounds = []
        for obj in model.objects:
            points, faces = trimesh.sample.sample_surface(obj.mesh, 3000, seed=0)
            rounds.append(side_roundness(points, obj.mesh.face_normals[faces])[0])
        model.info["round"] = bool(rounds) and all(np.isfinite(r) and r < ROUND_OBJECT for r in rounds)
    return bool(model.info["round"])


def shape_evidence(cloud: np.ndarray, model: CategoryModel) -> str:
    """Where ``model``'s training objects are all round (``round_model``) and the cloud's sides are not
    (``perception.membership.side_roundness`` above ``ROUND_RATIO`` times its noise): that, in words;
    "" otherwise, and for a cloud with too few side points to judge."""
    if not round_model(model):
        return ""
    residual, noise = side_roundness(cloud)
    if not residual > ROUND_RATIO * max(noise, ROUND_NOISE_FLOOR):
        return ""
    return (
        f"its sides are not round as every training object's are: circles fitted to its horizontal slices leave "
        f"{1000 * residual:.1f} mm (the cloud's noise {1000 * noise:.1f} mm), flat faces or corners"
    )


def shape_refusal(evidence: str, category: str) -> str:
    """The refusal reason of a cloud whose shape no training object has (``shape_evidence``'s words)."""
    return f"unlike every model: {evidence}; not a {category} (a box?)"


def size_refusal(evidence: str, category: str) -> str:
    """The refusal reason of a cloud larger than every training object (``size_evidence``'s words)."""
    return f"larger than every model: {evidence}; not a {category}, or the cloud holds more than the object"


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
