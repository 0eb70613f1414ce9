"""The paper's §6 study: robot error models, Table 2's causes, the sign test, the family imports."""

from __future__ import annotations

import numpy as np
import pytest

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.experiments.paper import misregistered, paper_placements, shape_distance, summarise
from catgrasp_jax.experiments.robot_errors import RobotErrors, believed, executed, perfect_calibration
from catgrasp_jax.experiments.scoring import outcome_code, sign_test
from catgrasp_jax.geometry import matrix_to_pose, pose_to_matrix
from catgrasp_jax.objects import make_object
from catgrasp_jax.sim.trial import COLLISION, FAILURE, PARTIAL, SUCCESS


def _matrix(pose):
    return np.asarray(pose_to_matrix(np.asarray(pose, float), xp=np), float)


def test_a_perfect_robot_changes_nothing():
    draw = RobotErrors.none().draw(np.random.default_rng(0), np.array([0.5, -0.3, 0.6]))
    np.testing.assert_allclose(draw.hand_eye, np.eye(4), atol=1e-15)
    np.testing.assert_allclose(draw.arm, np.eye(4), atol=1e-15)
    pts = np.random.default_rng(1).normal(size=(20, 3))
    np.testing.assert_allclose(believed(pts, draw), pts, atol=1e-15)
    pose = np.array([0.1, 0.0, 0.2, 0.3, -0.2, 1.0])
    np.testing.assert_allclose(executed(pose, draw), pose, atol=1e-12)


def test_hand_eye_error_turns_about_the_camera_and_perfect_calibration_undoes_it():
    camera = np.array([0.6, -0.4, 0.5])
    errors = RobotErrors(hand_eye_position=0.0, hand_eye_rotation=np.deg2rad(2.0))
    draw = errors.draw(np.random.default_rng(3), camera)
    # a pure rotation about the optical centre leaves the camera where it is and moves the object
    np.testing.assert_allclose(believed(camera[None], draw)[0], camera, atol=1e-12)
    assert np.linalg.norm(believed(np.zeros((1, 3)), draw)[0]) > 1e-4
    # E⁻¹ ∘ (E ∘ X) = X: the counterfactual command of a plan made in the believed frame
    true_pose = np.array([0.05, -0.02, 0.15, 0.2, 0.1, -2.0])
    seen = np.asarray(matrix_to_pose(draw.hand_eye @ _matrix(true_pose), xp=np))
    np.testing.assert_allclose(_matrix(perfect_calibration(seen, draw)), _matrix(true_pose), atol=1e-12)


def test_error_draws_have_the_stated_sigma_and_repeat_from_the_seed():
    errors = RobotErrors(hand_eye_position=0.004, hand_eye_rotation=0.0, arm_position=0.002, arm_rotation=0.0)
    rng = np.random.default_rng(7)
    draws = [errors.draw(rng, np.zeros(3)) for _ in range(3000)]
    t = np.stack([d.hand_eye[:3, 3] for d in draws])
    a = np.stack([d.arm[:3, 3] for d in draws])
    assert abs(t.std() - 0.004) < 0.0003 and abs(a.std() - 0.002) < 0.00015
    one = errors.draw(np.random.default_rng([89, 5]), np.ones(3))
    two = errors.draw(np.random.default_rng([89, 5]), np.ones(3))
    np.testing.assert_array_equal(one.hand_eye, two.hand_eye)
    rot = RobotErrors(hand_eye_rotation=np.deg2rad(1.0)).draw(np.random.default_rng(2), np.zeros(3)).hand_eye
    np.testing.assert_allclose(rot[:3, :3] @ rot[:3, :3].T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize(
    "kwargs", [{"hand_eye_position": -0.001}, {"arm_rotation": float("nan")}, {"table_threshold": 3.0}]
)
def test_bad_error_models_are_refused(kwargs):
    with pytest.raises(CatgraspInputError):
        RobotErrors(**kwargs)


def test_sign_test_is_the_exact_binomial_of_the_untied_pairs():
    codes = np.array([1] * 9 + [-1] + [0] * 5)
    base = np.array([0] * 9 + [0] + [0] * 5)
    t = sign_test(codes, base)
    assert (t["better"], t["worse"], t["ties"]) == (9, 1, 5)
    assert t["p"] == pytest.approx(22 / 1024)  # 2 (C(10, 9) + C(10, 10)) / 2^10
    assert sign_test(np.zeros(4, int), np.zeros(4, int))["p"] == 1.0
    with pytest.raises(CatgraspInputError):
        sign_test(np.zeros(3, int), np.zeros(4, int))
    assert [outcome_code(o) for o in (SUCCESS, PARTIAL, FAILURE, COLLISION)] == [1, 0, -1, -1]


def test_misregistered_by_position_and_by_an_upside_down_fit():
    truth = _matrix([0.02, 0.01, 0.0, 0.0, 0.0, 0.7])
    assert not misregistered(truth, truth)
    assert misregistered(_matrix([0.045, 0.01, 0.0, 0.0, 0.0, 0.7]), truth)  # 25 mm off
    assert not misregistered(_matrix([0.02, 0.01, 0.0, np.deg2rad(10), 0.0, 0.7]), truth)
    assert misregistered(truth @ _matrix([0.0, 0.0, 0.0, np.pi, 0.0, 0.0]), truth)  # upside down


def test_summary_counts_causes_as_shares_of_all_grasps():
    names = {1: "success", 0: "partial", -1: "failure"}
    causes = {"laplace": "registration", "best_single": "shape dissimilarity"}
    pairs = [(1, 1), (1, -1), (1, 0), (-1, 1), (0, 0)]
    rows = [
        {"case": k, "method": m, "outcome": names[c], "code": c, "cause": "" if c == 1 else causes[m]}
        for k, pair in enumerate(pairs)
        for m, c in zip(("laplace", "best_single"), pair, strict=True)
    ]
    s = summarise(rows)
    lap = s["methods"]["laplace"]
    assert lap["not_success_rate"] == pytest.approx(0.4) and lap["failure_rate"] == pytest.approx(0.2)
    assert lap["causes"]["registration"] == pytest.approx(0.4) and lap["causes"]["reachability"] is None
    assert s["methods"]["best_single"]["causes"]["shape dissimilarity"] == pytest.approx(0.6)  # codes 1, -1, 0, 1, 0
    assert (s["sign_test"]["laplace_vs_best_single"]["better"], s["sign_test"]["laplace_vs_best_single"]["worse"]) == (
        2,
        1,
    )


def test_the_arm_of_the_set_up_reaches_the_table_and_is_counted_as_table_2s_first_cause():
    from catgrasp_jax.arm import LBR4
    from catgrasp_jax.arm.reach import Mount
    from catgrasp_jax.experiments.paper import ARM_OFFSET, _arm_limits

    cloud = np.random.default_rng(0).normal([0.0, 0.0, 0.05], 0.02, size=(300, 3))  # a mug-sized blob
    limits = _arm_limits(Mount.make(LBR4), cloud)
    np.testing.assert_allclose(limits.cloud_base.mean(axis=0)[0], ARM_OFFSET, atol=0.01)
    top = np.array([0.0, 0.0, 0.2, np.pi, 0.0, 0.0])  # above the table origin, palm down
    far = np.array([0.6, 0.0, 0.2, np.pi, 0.0, 0.0])  # 1.3 m from the arm's base
    verdicts = limits.violations(np.stack([top, far]))
    assert verdicts[0] == "" and verdicts[1].startswith("unreachable")
    rows = [
        {"case": 0, "method": "laplace", "outcome": "failure", "code": -1, "cause": "reachability", "unreachable": "x"},
        {"case": 1, "method": "laplace", "outcome": "success", "code": 1, "cause": "", "unreachable": ""},
    ]
    assert summarise(rows)["methods"]["laplace"]["causes"]["reachability"] == pytest.approx(0.5)


def test_shape_distance_is_zero_to_itself_and_grows_with_the_difference():
    a, b = make_object("mug", 3), make_object("mug", 150)
    assert shape_distance(a, [a]) < 1e-3
    assert shape_distance(a, [b]) > shape_distance(a, [a, b]) - 1e-12
    assert shape_distance(a, [b]) > 2e-3


def test_family_object_is_cached_and_unknown_families_refused(tmp_path):
    from catgrasp_jax.objects.families import family_object

    box = family_object("distractor:mug/tea_box", cache=tmp_path)
    assert len(list(tmp_path.glob("*.pkl"))) == 1
    again = family_object("distractor:mug/tea_box", cache=tmp_path)
    np.testing.assert_array_equal(again.mesh.vertices, box.mesh.vertices)
    assert box.name == "distractor:mug/tea_box@0" and box.mass > 0
    with pytest.raises(CatgraspInputError, match="no family"):
        family_object("mug/not_a_family", cache=tmp_path)


@pytest.mark.slow
def test_with_a_perfect_robot_every_failure_has_a_cause_but_robot_error():
    mug = make_object("mug", 100)
    result = paper_placements("upright", RobotErrors.none(), quick=True, progress=False, mugs=[mug])
    rows = result["rows"]
    assert len(rows) == 3 * 4 and result["conditions"]["z_min"] == 0.05
    for r in rows:
        # no errors: the executed grasp is the perfect robot's, the same trial, the same outcome
        assert r["outcome"] == r["perfect_robot_outcome"]
        assert r["cause"] != "robot error"
        assert (r["cause"] == "") == (r["outcome"] == "success")
        assert r["pose"][2] >= 0.05 - 1e-6 or r["method"] == "best_single"
    assert set(result["summary"]["sign_test"]) == {f"{m}_vs_best_single" for m in ("gaussian", "gaussian_r", "laplace")}


def test_segmentation_leftovers_are_the_table_ring_at_the_base():
    from catgrasp_jax.experiments.cases import LEFTOVER_RADIUS, leftovers
    from catgrasp_jax.perception.segment import TABLE_CUT

    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(-0.3, 0.3, (4000, 2)), rng.normal(0.0, 0.003, 4000)])
    mug = np.column_stack(
        [0.04 * np.cos(t := rng.uniform(0, 2 * np.pi, 500)), 0.04 * np.sin(t), rng.uniform(0.01, 0.1, 500)]
    )
    kept = leftovers(np.concatenate([table, mug]), mug, 0.003)
    assert 0 < len(kept) < 0.05 * len(table)
    assert np.all((kept[:, 2] > 0.003) & (kept[:, 2] <= TABLE_CUT))
    r = np.linalg.norm(kept[:, :2], axis=1)
    assert np.all(np.abs(r - 0.04) <= LEFTOVER_RADIUS + 1e-9)


def test_registration_noise_moves_fits_on_the_table_with_the_stated_sigma():
    from catgrasp_jax.experiments.paper import paper_sweep, perturb_fits
    from catgrasp_jax.perception.registration import Fit

    t = _matrix([0.03, -0.02, 0.0, 0.0, 0.0, 0.4])
    fits = [Fit(t, np.asarray(matrix_to_pose(t, xp=np)), 0.002, 0.002, 0.001, 0.9, 0.1) for _ in range(4000)]
    same = perturb_fits(fits[:3], 0.0, 0.0, np.random.default_rng(0))
    assert all(np.array_equal(f.transform, t) for f in same)
    moved = perturb_fits(fits, 0.005, np.deg2rad(5.0), np.random.default_rng(1), upright=True)
    shifts = np.stack([f.transform[:3, 3] - t[:3, 3] for f in moved])
    assert np.all(shifts[:, 2] == 0.0) and abs(shifts[:, :2].std() - 0.005) < 0.0004
    ups = np.stack([f.transform[:3, 2] for f in moved])
    np.testing.assert_allclose(ups, np.tile([0.0, 0.0, 1.0], (len(moved), 1)), atol=1e-12)  # still standing
    yaw = np.array([np.arctan2(f.transform[1, 0], f.transform[0, 0]) for f in moved]) - 0.4
    assert abs(yaw.std() - np.deg2rad(5.0)) < np.deg2rad(0.4)
    np.testing.assert_allclose(_matrix(moved[7].pose), moved[7].transform, atol=1e-12)
    tilted = perturb_fits(fits[:50], 0.0, np.deg2rad(5.0), np.random.default_rng(2), upright=False)
    assert max(abs(f.transform[2, 2]) for f in tilted) < 1.0  # 6-DOF noise tilts the fits
    with pytest.raises(CatgraspInputError, match="sweep kind"):
        paper_sweep(kind="lighting")


def _fake_run(codes: dict[str, list[int]], objects: list[str]) -> dict:
    names = {1: "success", 0: "partial", -1: "failure"}
    rows = [
        {
            "case": f"{objects[k % len(objects)]}#{k}",
            "object": objects[k % len(objects)],
            "method": m,
            "outcome": names[c],
            "code": c,
            "cause": "" if c == 1 else "other",
        }
        for m, cs in codes.items()
        for k, c in enumerate(cs)
    ]
    conditions = {
        "objects": objects,
        "scenes": len(codes["laplace"]),
        "task": "top",
        "z_min": 0.05,
        "model": ["a", "b"],
        "robot_errors": __import__("dataclasses").asdict(RobotErrors()),
        "seed": 0,
        "trial": "full",
        "validation_jitter": 0.0,
    }
    return {"summary": summarise(rows), "rows": rows, "conditions": conditions, "seconds": 1.0}


def test_paper_files_hold_the_documented_keys_and_pictures(tmp_path):
    import json

    from catgrasp_jax.experiments.paper_report import plot_sweep, write_placements

    objects = ["mug/a@0", "mug/b@0"]
    codes = {
        "gaussian": [1, 1, 0, 1],
        "gaussian_r": [1, 0, 0, 1],
        "laplace": [1, 1, 1, 1],
        "best_single": [1, 0, -1, -1],
    }
    run = _fake_run(codes, objects)
    distances = {"mug/a@0": 0.002, "mug/b@0": 0.004}
    paths = write_placements(
        tmp_path, {"upright": run, "6dof": run}, {"upright": run, "6dof": run}, distances, "x", False
    )
    record = json.loads(paths[0].read_text())
    lap = record["methods"]["laplace"]
    assert lap["not_success_rate"] == 0.0 and record["methods"]["best_single"]["not_success_rate"] == 0.75
    assert set(lap["causes"]) == {"reachability", "registration", "robot error", "shape dissimilarity", "other"}
    assert record["sign_test"]["laplace_vs_best_single"]["p"] == pytest.approx(0.25)  # 3 better of 3: 2 / 2^3
    assert set(record["six_dof"]["methods"]) == set(codes) and set(record["validation_jitter"]) == {"upright", "6dof"}
    text = paths[1].read_text()
    assert "not modelled" in text and "3 / 0 / 1, p = 0.25" in text and "validation_jitter 4 mm" in text
    assert paths[2].stat().st_size > 20_000
    # with an arm the page names it and whether the objective had the reach term
    from catgrasp_jax.experiments.paper_report import paper_markdown

    armed = {**run, "conditions": {**run["conditions"], "arm": {"name": "lbr4", "offset_m": 0.7, "reach_term": True}}}
    page = paper_markdown({"upright": armed}, distances, "x")
    assert "the lbr4 arm 0.70 m behind the table" in page and "with the reach term" in page
    level = {
        "position": 0.0,
        "rotation": 0.0,
        "methods": run["summary"]["methods"],
        "sign_test": run["summary"]["sign_test"],
    }
    sweep = {"hand_eye": {"levels": [level, level]}, "registration": {"levels": [level]}}
    plot_sweep(sweep, run, distances, tmp_path / "sweep.png")
    assert (tmp_path / "sweep.png").stat().st_size > 20_000
