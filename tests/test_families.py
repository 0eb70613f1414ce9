"""The novel-object families (objects.families) and the confidence model (planner.confidence)."""

import numpy as np
import pytest

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects.families import BENCH_MODELS, DISTRACTORS, FAMILIES, VARIANT_SCALES, vessel
from catgrasp_jax.planner.confidence import FEATURES, Confidence, fit_confidence, predict_confidence


def test_every_category_has_eight_families_of_closed_shells_at_product_sizes():
    sizes = {
        "mug": (0.05, 0.15),
        "cup": (0.08, 0.15),
        "bottle": (0.17, 0.33),
        "can": (0.06, 0.17),
        "hammer": (0.2, 0.42),
    }
    for category, families in FAMILIES.items():
        assert category in BENCH_MODELS and len(families) >= 8, category
        for name, fam in families.items():
            mesh = fam.mesh()
            for shell in mesh.split(only_watertight=False):
                assert shell.is_watertight and shell.volume > 0, (category, name)
            ext = (mesh.bounds[1] - mesh.bounds[0]) * (fam.scale or 1.0)
            lo, hi = sizes[category]
            assert lo <= ext.max() <= hi, (category, name, ext)
            if fam.up == "z":
                assert mesh.bounds[0][2] == pytest.approx(0.0, abs=1e-9)  # resting on z = 0
    assert sum(f.scale == 0.001 and f.up == "y" for fams in FAMILIES.values() for f in fams.values()) >= 2


def test_variants_scale_a_family_and_bad_variants_are_refused():
    fam = FAMILIES["mug"]["paper_green"]
    base, big = fam.mesh(0), fam.mesh(2)
    ratio = (big.bounds[1] - big.bounds[0]) / (base.bounds[1] - base.bounds[0])
    np.testing.assert_allclose(ratio, VARIANT_SCALES[2], rtol=5e-3)  # the handle ends sit 2 mm in, at any size
    with pytest.raises(CatgraspInputError, match="variant"):
        fam.mesh(len(VARIANT_SCALES))


def test_a_vessel_has_its_wall_and_cavity():
    """A straight vessel of radius 40 mm, wall 4 mm, floor 6 mm: its volume is the annulus plus the floor."""
    r, h, t, b = 0.04, 0.1, 0.004, 0.006
    mesh = vessel(lambda z: np.full_like(np.asarray(z, float), r), h, t, b, sections=256, samples=8)
    expected = np.pi * (r**2 - (r - t) ** 2) * (h - b) + np.pi * r**2 * b
    assert mesh.is_watertight and mesh.volume == pytest.approx(expected, rel=2e-3)
    with pytest.raises(CatgraspInputError):
        vessel(lambda z: np.full_like(np.asarray(z, float), 0.003), h, t, b)


def test_distractors_are_no_models_category():
    for model, table in DISTRACTORS.items():
        assert model in {m for m, _ in BENCH_MODELS.values()}
        own = {c for c, (m, _) in BENCH_MODELS.items() if m == model}
        assert not any(f.category in own for f in table.values()), model
        assert {"bowl", "plate", "cereal_box", "pot"} <= set(table)


def _synthetic(n=400, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1, size=(n, len(FEATURES)))
    logit = 4.0 * (x[:, 0] - 0.5) + 2.0 * (x[:, 1] - 0.5)
    tasks = ["top" if k % 2 else "side" for k in range(n)]
    logit += np.where(np.array(tasks) == "top", -1.0, 0.5)
    y = rng.uniform(size=n) < 1.0 / (1.0 + np.exp(-logit))
    return x, tasks, y


def test_the_confidence_model_recovers_a_logistic_law_and_round_trips():
    x, tasks, y = _synthetic(4000)
    conf = fit_confidence(x, tasks, y, l2=0.1)
    w = conf.weights / conf.scale  # per unit of the raw features
    assert w[0] == pytest.approx(4.0, rel=0.15) and w[1] == pytest.approx(2.0, rel=0.25)
    assert np.all(np.abs(w[2:]) < 0.5)
    assert conf.task_bias["side"] - conf.task_bias["top"] == pytest.approx(1.5, abs=0.3)
    again = Confidence.from_json(conf.to_json())
    probe = np.full(len(FEATURES), 0.5)
    assert predict_confidence(again, probe, "top") == pytest.approx(predict_confidence(conf, probe, "top"))
    assert 0.0 < predict_confidence(conf, probe, "unseen task") < 1.0
    hi, lo = probe.copy(), probe.copy()
    hi[0], lo[0] = 0.9, 0.1
    assert predict_confidence(conf, hi, "side") > predict_confidence(conf, lo, "side")  # monotone in stability


def test_the_confidence_model_refuses_bad_input():
    with pytest.raises(CatgraspInputError):
        fit_confidence(np.zeros((3, 2)), ["a"] * 3, np.zeros(3))
    with pytest.raises(CatgraspInputError):
        fit_confidence(np.zeros((0, len(FEATURES))), [], np.zeros(0))
    with pytest.raises(CatgraspInputError, match="features"):
        Confidence.from_json(
            {"features": ["stability"], "mean": [0], "scale": [1], "weights": [0], "task_bias": {}, "bias": 0, "l2": 1}
        )
