"""Training: task rules, automatic demonstrations, and the Eq. 6 covariance exploration."""

import numpy as np
import pytest

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects import make_object
from catgrasp_jax.sim import run_trials
from catgrasp_jax.sim.setup import build_setup
from catgrasp_jax.sim.trial import SUCCESS, TrialConfig
from catgrasp_jax.training.demonstrations import ExplorationConfig, explore_covariance, find_demonstrations
from catgrasp_jax.training.tasks import CATEGORY_TASKS, task_rule

QUICK = TrialConfig.quick()


def test_task_rules_cover_the_papers_tasks():
    assert set(CATEGORY_TASKS["mug"]) == {"top", "side", "handle"}
    assert set(CATEGORY_TASKS["bottle"]) == {"side"}
    assert set(CATEGORY_TASKS["hammer"]) == set(CATEGORY_TASKS["knife"]) == {"use"}
    mug = make_object("mug", 0)
    side = task_rule("mug", "side").seed(mug)
    handle = task_rule("mug", "handle").seed(mug)
    assert side[0] < 0 < handle[0]  # side grasp opposite the handle (+x), handle grasp from its side
    rng = np.random.default_rng(0)
    poses, spreads = task_rule("mug", "top").sample(mug, 20, rng)
    assert poses.shape == (20, 6) and np.all(poses[:, 2] >= 0.115)
    np.testing.assert_array_equal(poses[0], task_rule("mug", "top").seed(mug))
    with pytest.raises(CatgraspInputError, match="unknown task"):
        task_rule("mug", "pour")
    with pytest.raises(CatgraspInputError, match="no tasks"):
        task_rule("teapot", "top")


def test_a_grippers_task_rules_pinch_the_rim_and_straddle_what_fits_its_stroke():
    from catgrasp_jax.geometry import euler_to_matrix
    from catgrasp_jax.hand import get_hand
    from catgrasp_jax.training.tasks import hand_tasks

    franka = get_hand("franka")
    rules = hand_tasks("franka")
    assert {c: set(t) for c, t in rules.items()} == {c: set(t) for c, t in CATEGORY_TASKS.items()}
    assert hand_tasks("barrett_bh8_282") is CATEGORY_TASKS  # the Barrett's rules under its old name too
    mug = make_object("mug", 0)
    top = task_rule("mug", "top", "franka").seed(mug)
    rot = euler_to_matrix(top[3:], np)
    np.testing.assert_allclose(rot[:, 2], [0, 0, -1], atol=1e-12)  # approaching straight down
    np.testing.assert_allclose(np.abs(rot[:, 1]), [1, 0, 0], atol=1e-12)  # the fingers close radially
    lo, hi = mug.mesh.bounds
    assert top[0] < 0 and abs(-top[0] - mug.params["radius"]) < 0.005  # over the wall opposite the handle
    assert top[2] - franka.tcp[2] < hi[2] < top[2] - franka.tcp[2] + franka.finger_length  # the pads over the rim
    poses, spreads = rules["mug"]["side"].sample(mug, 10, np.random.default_rng(0))
    assert np.all(spreads == 0.0)  # no pre-shape
    narrow = make_object("bottle", 0)
    side = task_rule("bottle", "side", "franka").seed(narrow)
    if max(-narrow.mesh.bounds[0][1], narrow.mesh.bounds[1][1]) <= franka.half_stroke - 0.003:
        assert side[0] == pytest.approx(-franka.tcp[2])  # the pads' centre on the axis


def test_found_demonstration_is_stable_in_the_reference(mug_scene):
    (demo,) = find_demonstrations(
        [mug_scene], [(0, task_rule("mug", "side"))], samples=12, refine=4, config=QUICK, backend="mujoco"
    )
    assert demo is not None and demo.quality > 0 and demo.outcome == SUCCESS
    again = run_trials(mug_scene, demo.theta[None], spread=demo.spread, config=QUICK, backend="mujoco")
    assert again.outcome[0] == SUCCESS


def test_covariance_exploration_brackets_the_stable_region(mug_scene):
    obj = mug_scene.obj
    theta = np.array([-(obj.params["radius"] + 0.025), 0.0, 0.55 * obj.params["height"], 0.0, np.pi / 2, 0.0])
    from catgrasp_jax.training.store import Demonstration

    demo = Demonstration(0, "side", theta, 0.0, 0.1, SUCCESS)
    cfg = ExplorationConfig(bisections=1)
    (out,) = explore_covariance(mug_scene, [demo], cfg, config=QUICK, backend="mujoco")
    assert np.all(out.sigma > 0) and np.all(np.isfinite(out.sigma))
    assert np.all(out.resolution > 0)
    # The z DOF: half a palm's height down the palm box meets the table, so z is bounded below.
    assert out.sigma[2] * cfg.c < 0.05


@pytest.mark.parametrize("bisections", [0, 1, 2, 3])
def test_exploration_recovers_a_known_stability_box(monkeypatch, bisections):
    """Against a trial that is stable exactly inside a box around the grasp (half-widths r_j, one
    radius per DOF and direction), Eq. 6's Delta brackets r: lo <= r < hi, hi - lo = the resolution,
    1/2^b of the grid gap; two trial calls whatever b (the grid, then every bracket cut at once)."""
    from catgrasp_jax.sim.trial import FAILURE, TrialResult
    from catgrasp_jax.training import demonstrations
    from catgrasp_jax.training.store import Demonstration

    theta = np.array([0.01, -0.02, 0.08, 0.1, 1.2, -0.3])
    plus = np.array([0.011, 0.027, 0.0, 0.21, 0.5, 0.07])  # r_j for +steps (z: fails at once)
    minus = np.array([0.02, 0.003, 0.06, 0.13, 0.3, 0.9])  # r_j for -steps (last: beyond the grid)
    calls = []

    def box_trials(setups, poses, spread, object_index, config, backend):
        calls.append(len(poses))
        d = poses - theta
        ok = np.all((d <= plus + 1e-12) & (-d <= minus + 1e-12), axis=1)
        n = len(poses)
        out = np.where(ok, SUCCESS, FAILURE)
        zeros = np.zeros(n)
        return TrialResult(out, np.where(ok, 0.1, -1.0), zeros, zeros, zeros, ok, zeros, zeros.astype(bool))

    monkeypatch.setattr(demonstrations, "category_trials", box_trials)
    cfg = ExplorationConfig(bisections=bisections)
    (out,) = explore_covariance([None], [Demonstration(0, "top", theta, 0.0, 0.1, SUCCESS)], cfg)
    assert len(calls) == (2 if bisections else 1)
    steps = demonstrations._steps(cfg)
    grid = np.concatenate([np.zeros((6, 1)), steps, 2 * steps[:, -1:]], axis=1)
    for j in range(6):
        for r in (plus[j], minus[j]):
            k = np.searchsorted(grid[j], r, side="right") - 1  # the grid bracket [grid[k], grid[k+1])
            gap = grid[j, k + 1] - grid[j, k]
            assert out.resolution[j] >= gap / 2**bisections - 1e-12
    # Delta_j = mean of the two directions' lo (each within a resolution below r), sigma = Delta / c.
    delta = out.sigma * cfg.c
    floor = 0.5 * steps[:, 0]
    expect_hi = np.maximum(0.5 * (plus + minus), floor)
    assert np.all(delta <= expect_hi + 1e-12)
    assert np.all(delta >= np.maximum(0.5 * (plus + minus) - out.resolution, floor) - 1e-12)
    if bisections == 3:  # finer cuts: within an eighth of the coarsest grid gap
        assert np.all(np.abs(delta - expect_hi) <= np.max(np.diff(grid, axis=1), axis=1) / 8 + 1e-12)


def test_exploration_config_refuses_bad_values():
    with pytest.raises(ValueError, match="bisections"):
        ExplorationConfig(bisections=-1)
    with pytest.raises(ValueError, match="c must"):
        ExplorationConfig(c=0.0)


@pytest.mark.slow
def test_demonstrations_from_a_file_are_validated(tmp_path, mug_scene):
    import json

    from catgrasp_jax.training.train import load_demonstrations, train_category

    obj = mug_scene.obj
    good = [-(obj.params["radius"] + 0.015), 0.0, 0.55 * obj.params["height"], 0.0, np.pi / 2, 0.0]
    bad = [0.3, 0.3, 0.2, np.pi, 0.0, 0.0]  # nowhere near the mug
    path = tmp_path / "demos.json"
    path.write_text(
        json.dumps([{"object": "mug_0", "task": "side", "theta": good}, {"object": 0, "task": "top", "theta": bad}])
    )
    report: list[str] = []
    model = train_category(
        "mug",
        objects=[obj],
        demonstrations=path,
        samples=4,
        refine=0,
        config=TrialConfig(),
        backend="mujoco",
        progress=False,
        report=report,
        exploration=ExplorationConfig(bisections=0),
    )
    sources = {(d.task, d.source) for d in model.demonstrations}
    assert ("side", "file") in sources and not any(t == "top" for t, _ in sources), report
    assert any("top" in line and "not stable" in line for line in report)
    assert all(np.all(d.sigma > 0) for d in model.demonstrations)
    assert len(model.clouds) == 1 and model.clouds[0].shape == (3000, 3)
    for text, match in [
        ("{", "not valid JSON"),
        ('[{"object": 5, "task": "side", "theta": [0,0,0,0,0,0]}]', "not one of"),
        ('[{"object": 0, "task": "pour", "theta": [0,0,0,0,0,0]}]', "unknown task"),
        ('[{"object": 0, "task": "side", "theta": [0,0,0]}]', "6 finite"),
    ]:
        path.write_text(text)
        with pytest.raises(CatgraspInputError, match=match):
            load_demonstrations(path, [obj], CATEGORY_TASKS["mug"])


@pytest.mark.slow
def test_train_and_inspect_commands(tmp_path, capsys):
    from catgrasp_jax.cli import main
    from catgrasp_jax.training import load_model

    out = tmp_path / "mug"
    assert (
        main(
            [
                "train",
                "--category",
                "mug",
                "--objects",
                "1",
                "--samples",
                "8",
                "--quick",
                "--no-progress",
                "--backend",
                "mujoco",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    model = load_model(out)
    assert model.category == "mug" and len(model.objects) == 1
    for d in model.demonstrations:  # every stored demonstration is stable again in the C reference
        res = run_trials(
            build_setup(model.objects[d.object_index]), d.theta[None], spread=d.spread, config=QUICK, backend="mujoco"
        )
        assert res.outcome[0] == SUCCESS
    assert main(["inspect", str(out)]) == 0
    text = capsys.readouterr().out
    assert "category mug" in text and model.objects[0].name in text
    assert any((out / "pictures").glob("*.png")) or not model.demonstrations
    assert main(["inspect", str(tmp_path / "missing")]) == 2


def test_task_tightness_orders_tasks_by_their_sigmas():
    from dataclasses import replace

    from catgrasp_jax.data import default_model
    from catgrasp_jax.training.inspect import task_tightness, tightness_table

    model = default_model("mug")
    scale = {"top": 1.0, "side": 2.0, "handle": 0.5}
    demos = tuple(replace(d, sigma=np.full(6, 0.002) * scale[d.task]) for d in model.demonstrations)
    t = task_tightness(replace(model, demonstrations=demos))
    assert t["handle"]["geometric_mean_scaled"] < t["top"]["geometric_mean_scaled"] < t["side"]["geometric_mean_scaled"]
    np.testing.assert_allclose(t["side"]["median_sigma"], 0.004)
    assert "handle" in tightness_table(model)


@pytest.mark.slow
def test_train_a_category_of_your_own_meshes(tmp_path, capsys):
    """``catgrasp train --meshes --category --tasks``: y-up millimetre OBJ files of a category with no
    built-in rules, one box-relative task rule, the stored model plans a novel member and refuses a box."""
    import json

    from catgrasp_jax.cli import main
    from catgrasp_jax.experiments.cases import make_case
    from catgrasp_jax.objects.distractors import make_distractor
    from catgrasp_jax.planner import plan
    from catgrasp_jax.training import load_model

    y_up = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])
    from catgrasp_jax.objects.mug import make_mug

    # two cups of a size (the mug generator spans espresso cups to tall mugs; a one-object model
    # explains only its own size)
    mesh = make_mug(3, radius=0.038, height=0.095, taper=0.05, wall=0.004).mesh.copy()
    mesh.apply_transform(y_up)
    mesh.apply_scale(1000.0)
    (tmp_path / "meshes").mkdir()
    mesh.export(tmp_path / "meshes" / "cup_a.obj")
    tasks = {
        "side": {
            "box": [-1, 0, 0.1],
            "offset": [-0.025, 0, 0],
            "euler": [0, 1.5708, 0],
            "half_width": [0.01, 0.012, 0.015, 0.1, 0.1, 0.25],
        }
    }
    (tmp_path / "tasks.json").write_text(json.dumps({"tasks": tasks}))
    # 16 samples: with 8 the quick search's best side grasp was marginal in the full trial (the plan on
    # the novel cup then failed its validation on the one model)
    base = ["train", "--category", "cup", "--quick", "--no-progress", "--backend", "mujoco", "--samples", "16"]
    files = ["--meshes", str(tmp_path / "meshes" / "*.obj"), "--scale", "0.001", "--up", "y"]
    out = tmp_path / "cup"
    assert main([*base, *files, "--tasks", str(tmp_path / "tasks.json"), "--out", str(out)]) == 0
    model = load_model(out)
    assert model.category == "cup" and model.tasks == ("side",) and len(model.demonstrations) == 1
    lo, hi = model.objects[0].mesh.bounds  # z up, on the table, metres
    assert lo[2] == pytest.approx(0.0, abs=1e-9) and 0.08 < hi[2] < 0.12
    mug = make_case(make_mug(6, radius=0.040, height=0.090, taper=0.08, wall=0.0045), seed=2)
    planned = plan(mug.cloud, model, "side", viewpoint=mug.camera_position, backend="mujoco")
    assert planned.status == "ok", planned.reason
    box = make_case(make_distractor(2), seed=2)
    refused = plan(box.cloud, model, "side", viewpoint=box.camera_position, validate=False)
    assert refused.status == "refused"  # a box of household size: not a cup, or larger than every cup
    assert refused.reason.startswith(("no model fits", "larger than every model")), refused.reason
    # a category without built-in rules needs its tasks; bad task files say what is wrong
    assert main([*base, *files, "--out", str(tmp_path / "x")]) == 2
    (tmp_path / "bad.json").write_text(json.dumps({"tasks": {"side": {"box": [0, 0], "half_width": [0] * 6}}}))
    assert main([*base, *files, "--tasks", str(tmp_path / "bad.json"), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "give --tasks" in err and "box: expected 3 finite numbers" in err


def test_an_objects_rest_is_its_scene_everywhere():
    """An imported hammer lies on the tools' rest like the shipped hammer model's objects; a stated
    ``rest_height`` replaces the category's rule (``sim.setup.table_height``)."""
    from catgrasp_jax.sim.setup import TOOL_REST_HEIGHT, table_height

    assert table_height("hammer") == -TOOL_REST_HEIGHT and table_height("mug") == 0.0
    assert table_height("cup", 0.05) == -0.05 and table_height("hammer", 0.0) == 0.0
    for obj, want in ((make_object("hammer", 0), -TOOL_REST_HEIGHT), (make_object("mug", 0), 0.0)):
        scene = build_setup(obj)
        top = scene.model.geom_pos[scene.table_geom][2]  # a plane
        assert top == pytest.approx(want, abs=1e-9)
    import dataclasses

    raised = dataclasses.replace(make_object("mug", 0), params={**make_object("mug", 0).params, "rest_height": 0.05})
    scene = build_setup(raised)
    top = scene.model.geom_pos[scene.table_geom][2]
    assert top == pytest.approx(-0.05, abs=1e-9)
