"""The planner end to end on the shipped mug model: choice rule, best single, batching, the
observed-cloud collision check, errors, and the line between the planner and the true object."""

import json
import os
import subprocess
import sys
import threading
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from catgrasp_jax.cli import main
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.experiments.cases import make_case
from catgrasp_jax.geometry import compose_poses
from catgrasp_jax.objects import make_object
from catgrasp_jax.perception import fanout
from catgrasp_jax.planner import (
    RULES,
    PlannerConfig,
    best_single,
    build_scene_for,
    build_scenes_for,
    plan,
    plan_batch,
    register_many,
)
from catgrasp_jax.processes import caller_script_hidden
from catgrasp_jax.sim.clearance import hand_shape, points_in_hand
from catgrasp_jax.sim.trial import TrialConfig

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def novel_scene():
    return make_case(make_object("mug", 201), seed=3)


@pytest.fixture(scope="module")
def side_plan(mug_model, novel_scene):
    return plan(novel_scene.cloud, mug_model, "side", backend="mujoco", lazy_validation=False)


def test_plan_holds_candidates_fits_and_a_consistent_choice(side_plan, mug_model):
    p = side_plan
    assert p.pose.shape == (6,) and np.all(np.isfinite(p.pose))
    assert len(p.fits) == len(mug_model.objects) and np.isclose(p.fit_weights.sum(), 1.0)
    assert p.rule in RULES and 0 <= p.chosen < len(p.candidates)
    for c in p.candidates:
        assert 0.0 <= c.stability <= 1.0 and len(c.outcomes) == len(c.validated_on) == 3
        assert c.pose[2] >= PlannerConfig().z_min - 1e-6
    # The validation models are the three best-fitting ones.
    assert set(p.candidates[0].validated_on) == set(np.argsort(-p.fit_weights)[:3].tolist())
    free = [k for k, c in enumerate(p.candidates) if not c.rejected]
    passing = [k for k in free if p.candidates[k].stability >= 0.5]
    if passing:
        assert p.rule == RULES[0]
        assert p.chosen == max(passing, key=lambda k: p.candidates[k].log_objective)
    else:
        assert p.chosen == max(free, key=lambda k: (p.candidates[k].stability, p.candidates[k].log_objective))
    # Candidates are distinct start results: every valid start belongs to exactly one.
    starts = sorted(s for c in p.candidates for s in c.starts)
    assert starts == sorted(np.flatnonzero(p.result.start_valid).tolist())
    assert set(p.timings) >= {"registration", "optimisation", "validation", "compile"}  # compile apart
    json.dumps(p.to_json())  # serialisable


def test_best_single_is_the_best_fitting_models_grasp_through_its_registration(side_plan, mug_model):
    p = side_plan
    order = np.argsort([f.epsilon for f in p.fits])
    i = next(int(i) for i in order if any(d.object_index == i for d in mug_model.demos_for("side")))
    demo = max((d for d in mug_model.demos_for("side") if d.object_index == i), key=lambda d: d.quality)
    assert p.best_single.model == i
    np.testing.assert_allclose(p.best_single.pose, np.asarray(compose_poses(p.fits[i].pose, demo.theta)), atol=1e-6)
    again = best_single(mug_model, p.fits, "side")
    np.testing.assert_allclose(again.pose, p.best_single.pose)


def test_batched_planning_equals_one_scene_at_a_time(mug_model, novel_scene):
    other = make_case(make_object("mug", 202), seed=4)
    clouds = [novel_scene.cloud, other.cloud]
    fits = register_many(clouds, mug_model, PlannerConfig().registration, workers=1)
    batch = plan_batch(clouds, mug_model, "top", fits=fits, validate=False)
    for k, cloud in enumerate(clouds):
        single = plan(cloud, mug_model, "top", fits=fits[k], validate=False)
        np.testing.assert_allclose(batch[k].pose, single.pose, atol=2e-4)
        assert batch[k].rule == RULES[3]


@pytest.mark.slow
def test_chunked_planning_overlaps_registration_and_gives_the_same_plans(mug_model, novel_scene, monkeypatch):
    """``PlannerConfig.chunk``: the clouds in chunks, the next chunk registered on a background thread
    while this one is solved and validated; the plans are those of one chunk. The last, shorter chunk
    is solved padded to the chunk's size (one compiled shape)."""
    from catgrasp_jax.planner import pipeline

    clouds = [novel_scene.cloud] + [make_case(make_object("mug", 202 + k), seed=4 + k).cloud for k in range(2)]
    settings = dict(backend="mujoco", trial=TrialConfig.quick(), workers=1, lazy_validation=False)
    whole = plan_batch(clouds, mug_model, "top", **settings)
    solved, solve = [], pipeline.solve
    monkeypatch.setattr(
        pipeline, "solve", lambda scenes, *a, **k: solved.append(len(scenes.means)) or solve(scenes, *a, **k)
    )
    chunked = plan_batch(clouds, mug_model, "top", chunk=2, **settings)
    assert solved == [2, 2]
    for a, b in zip(whole, chunked, strict=True):
        np.testing.assert_allclose(b.pose, a.pose, atol=1e-6)
        assert (b.status, b.rule, b.chosen) == (a.status, a.rule, a.chosen)
        np.testing.assert_allclose([c.stability for c in b.candidates], [c.stability for c in a.candidates])
        np.testing.assert_allclose([f.transform for f in b.fits], [f.transform for f in a.fits], atol=1e-9)
    assert set(chunked[0].timings) == set(whole[0].timings)
    assert all(p.timings == chunked[0].timings for p in chunked)  # the batch's share, summed over chunks


def test_register_chunks_registers_one_chunk_ahead_in_order(mug_model):
    clouds = [mug_model.clouds[i][::4] for i in range(5)]
    params = PlannerConfig().registration
    threads = []
    real = fanout.register_many

    def spy(*args, **kwargs):
        threads.append(threading.current_thread().name)
        return real(*args, **kwargs)

    chunks = [clouds[:2], clouds[2:4], clouds[4:]]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(fanout, "register_many", spy)
        out = list(fanout.register_chunks(chunks, mug_model, params, 0, workers=1, device="numpy"))
    assert [len(fits) for fits, _ in out] == [2, 2, 1] and all(sec > 0 for _, sec in out)
    assert all(name.startswith("catgrasp-registration") for name in threads)  # never the caller's thread
    expected = register_many(clouds, mug_model, params, 0, workers=1)
    got = [fs for fits, _ in out for fs in fits]
    np.testing.assert_allclose(
        [[f.transform for f in fs] for fs in got], [[f.transform for f in fs] for fs in expected], atol=1e-9
    )
    # A pool the caller keeps: every chunk registers on it, and it is still open afterwards.
    before = {k: os.environ.get(k) for k in fanout.WORKER_ENV}
    with fanout.registration_pool(mug_model, 2) as pool:
        kept = list(fanout.register_chunks(chunks, mug_model, params, 0, workers=2, device="numpy", pool=pool))
        assert pool.submit(abs, -3).result() == 3
        # its workers: JAX on the CPU, one BLAS / OpenMP thread each
        assert {k: pool.submit(os.getenv, k).result() for k in fanout.WORKER_ENV} == fanout.WORKER_ENV
    assert {k: os.environ.get(k) for k in fanout.WORKER_ENV} == before  # the caller's environment back
    np.testing.assert_allclose(
        [[f.transform for f in fs] for fits, _ in kept for fs in fits],
        [[f.transform for f in fs] for fs in expected],
        atol=1e-9,
    )
    gen = fanout.register_chunks(chunks, mug_model, params, 0, workers=1, device="numpy")
    next(gen)
    gen.close()  # stopping early waits for the chunk in flight and returns
    with pytest.raises(CatgraspInputError, match="viewpoint lists"):
        list(fanout.register_chunks(chunks, mug_model, params, viewpoints=[None]))
    for bad in (0, -2, 1.5, True):
        with pytest.raises(CatgraspInputError, match="chunk"):
            PlannerConfig(chunk=bad)


_UNGUARDED_SCRIPT = """
import numpy as np
from catgrasp_jax.data import default_model
from catgrasp_jax.planner import PlannerConfig, register_many
model = default_model("mug")
clouds = [model.clouds[i][::4] for i in range(4)]
fits = register_many(clouds, model, PlannerConfig().registration, 0, 2)
np.save(OUT, np.stack([[f.transform for f in fs] for fs in fits]))
"""


@pytest.mark.timeout(300)
def test_registration_pool_runs_from_a_script_without_a_main_guard(tmp_path, mug_model):
    """Spawned workers must not re-run the caller's script (before the fix: the pool waited forever)."""
    out = tmp_path / "fits.npy"
    script = tmp_path / "unguarded.py"
    script.write_text(f"OUT = {str(out)!r}\n" + _UNGUARDED_SCRIPT)
    subprocess.run([sys.executable, str(script)], check=True, capture_output=True, timeout=240, cwd=tmp_path)
    pooled = np.load(out)
    clouds = [mug_model.clouds[i][::4] for i in range(4)]
    threaded = register_many(clouds, mug_model, PlannerConfig().registration, 0, workers=1)
    assert pooled.shape == (4, len(mug_model.objects), 4, 4)
    np.testing.assert_allclose(pooled, np.stack([[f.transform for f in fs] for fs in threaded]), atol=1e-6)
    main = sys.modules["__main__"]
    before = {k: main.__dict__.get(k) for k in ("__spec__", "__file__")}
    with caller_script_hidden():
        assert "__file__" not in main.__dict__ and getattr(main, "__spec__", None) is None
    assert {k: main.__dict__.get(k) for k in ("__spec__", "__file__")} == before


def test_mixture_components_are_registrations_composed_with_demonstrations(side_plan, mug_model):
    """X_ik = T_i ∘ θ_ik, Σ's position block rotated by T_i (diagonal kept); batched = one at a time."""
    fits = side_plan.fits
    moved = [f._replace(pose=f.pose + np.array([0.01, -0.02, 0.0, 0.0, 0.0, 0.3])) for f in fits]
    batch, spreads = build_scenes_for(mug_model, [fits, moved])
    assert batch.means.shape[:2] == (2, len(mug_model.objects)) and spreads.shape == batch.quality.shape
    for s, fs in enumerate([fits, moved]):
        one, spread = build_scene_for(mug_model, fs)
        np.testing.assert_allclose(np.asarray(batch.means[s]), np.asarray(one.means), atol=1e-6)
        np.testing.assert_allclose(np.asarray(batch.variances[s]), np.asarray(one.variances), rtol=1e-6)
        np.testing.assert_array_equal(spreads[s], spread)
    per = {}
    for d in mug_model.demonstrations:
        per.setdefault(d.object_index, []).append(d)
    for i, demos in per.items():
        for j, d in enumerate(demos):
            x = np.asarray(compose_poses(moved[i].pose, d.theta))
            np.testing.assert_allclose(np.asarray(batch.means[1, i, j]), x, atol=1e-5)
            assert bool(batch.mask[1, i, j]) and mug_model.tasks[int(batch.task[1, i, j])] == d.task
            # A rotation about z swaps the x/y variances' weights but keeps their sum and the z one.
            v = np.asarray(batch.variances[1, i, j])
            np.testing.assert_allclose(v[:2].sum(), np.sum(np.square(d.sigma[:2])), rtol=1e-4)
            np.testing.assert_allclose(v[2:], np.square(d.sigma[2:]), rtol=1e-4)


def test_open_hand_point_check_is_rigid_and_finds_points_in_the_palm(mug_scene):
    scene = mug_scene
    shape = hand_shape(scene, 0.0)
    pose = np.array([0.1, -0.05, 0.2, 0.3, -0.2, 1.0])
    from catgrasp_jax.geometry import pose_to_matrix

    mat = np.asarray(pose_to_matrix(pose), dtype=float)
    local = np.array([[0.0, 0.0, -0.03], [0.0, 0.0, -0.045], [0.3, 0.3, 0.3], [0.0, 0.0, 0.05]])
    world = local @ mat[:3, :3].T + mat[:3, 3]
    assert points_in_hand(pose, world, shape)[0] == 2  # the two inside the palm box
    assert points_in_hand(np.zeros(6), local, shape)[0] == 2  # same count in the palm frame
    assert points_in_hand(pose + np.array([1.0, 0, 0, 0, 0, 0]), world, shape)[0] == 0


def test_batched_open_hand_check_counts_as_the_numpy_one(mug_scene):
    """``batch_points_in_hand`` (one JAX program for many checks, float32) counts what ``points_in_hand``
    counts, check by check: clouds of different sizes, three spreads, poses around the points."""
    from catgrasp_jax.sim.clearance import batch_points_in_hand

    setup = mug_scene
    rng = np.random.default_rng(0)
    clouds = [rng.normal(size=(int(rng.integers(300, 2500)), 3)) * 0.05 for _ in range(5)]
    n = 60
    poses = np.concatenate([rng.normal(size=(n, 3)) * 0.05, rng.uniform(-np.pi, np.pi, (n, 3))], axis=1)
    which = rng.integers(0, len(clouds), n)
    shapes = [hand_shape(setup, float(x)) for x in rng.choice([0.0, 0.3, 1.0], n)]
    want = [points_in_hand(poses[i], clouds[which[i]], shapes[i])[0] for i in range(n)]
    got = batch_points_in_hand(poses, which, clouds, shapes)
    np.testing.assert_array_equal(got, want)
    assert np.count_nonzero(want) > n // 3  # the poses do meet the points
    assert batch_points_in_hand(np.zeros((0, 6)), [], clouds, []).shape == (0,)
    with pytest.raises(ValueError, match="one each"):
        batch_points_in_hand(poses, which[:-1], clouds, shapes)


def test_candidate_checks_are_the_same_batched_or_not(mug_model, novel_scene, monkeypatch):
    """The planner's checks with the batched JAX count (an accelerator's path) equal the NumPy ones."""
    from catgrasp_jax.planner import candidates

    settings = dict(validate=False, backend="mujoco", approach_distance=0.05, max_penetrating_points=10)
    ref = plan(novel_scene.cloud, mug_model, "top", **settings)
    monkeypatch.setattr(candidates, "_batched_checks", lambda: True)
    got = plan(novel_scene.cloud, mug_model, "top", **settings)
    assert [c.penetrating_points for c in got.candidates] == [c.penetrating_points for c in ref.candidates]
    assert [c.rejected for c in got.candidates] == [c.rejected for c in ref.candidates]


def test_a_candidate_through_the_observed_cloud_is_rejected(mug_model, novel_scene):
    # With no tolerance for observed points inside the hand and a huge margin on the negative side
    # (every point within 5 cm of a hand geom counts), every candidate is rejected and the rule says so.
    p = plan(novel_scene.cloud, mug_model, "top", max_penetrating_points=-1, validate=False, backend="mujoco")
    assert p.candidates and all("observed points" in c.rejected for c in p.candidates)  # not vacuous
    assert p.status == "refused" and p.to_json()["grasp"] is None


def test_bad_inputs_fail_clearly(mug_model, novel_scene):
    with pytest.raises(CatgraspInputError, match="task"):
        plan(novel_scene.cloud, mug_model, "pour")
    with pytest.raises(CatgraspInputError, match="millimetres|mm"):
        plan(novel_scene.cloud * 1000.0, mug_model, "top")
    with pytest.raises(CatgraspInputError):
        plan(novel_scene.cloud[:5], mug_model, "top")
    with pytest.raises(CatgraspInputError, match="density"):
        plan(novel_scene.cloud, mug_model, "top", density="cauchy")
    import dataclasses

    demos = tuple(d for d in mug_model.demonstrations if d.task != "handle")
    no_handle = dataclasses.replace(mug_model, demonstrations=demos)
    with pytest.raises(CatgraspInputError, match="no demonstration"):
        plan(novel_scene.cloud, no_handle, "handle")


def test_the_planner_says_what_is_wrong_with_a_cloud(mug_model, novel_scene):
    """Centimetres are not millimetres, a transposed array is not 3 points, dropped NaN rows are
    counted, and a cloud with the table still in it is refused instead of planned."""
    from catgrasp_jax.errors import CatgraspWarning
    from catgrasp_jax.perception import partial_view
    from catgrasp_jax.planner import check_cloud, object_size_range

    cloud = novel_scene.cloud
    lo, hi = object_size_range(mug_model)
    assert 0.01 < lo < 0.05 and 0.2 < hi < 0.6
    with pytest.raises(CatgraspInputError, match="centimetres"):
        plan(cloud * 100.0, mug_model, "top")
    with pytest.raises(CatgraspInputError, match="millimetres"):
        check_cloud(cloud * 1000.0, mug_model)
    with pytest.raises(CatgraspInputError, match="transposed"):
        plan(cloud.T, mug_model, "top")
    bad = cloud.copy()
    bad[:7] = np.nan
    bad[7:10, 2] = np.inf
    with pytest.warns(CatgraspWarning, match=f"dropped 10 of {len(cloud)} rows"):
        assert len(check_cloud(bad, mug_model)) == len(cloud) - 10
    raw = partial_view(make_object("mug", 201), np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.4]), seed=3).points
    with pytest.raises(CatgraspInputError, match="table"):
        plan(raw, mug_model, "top")
    np.testing.assert_array_equal(check_cloud(cloud, mug_model), cloud)  # a clean cloud passes untouched


def test_the_planner_never_sees_the_true_object(tmp_path, novel_scene):
    """Plan in a fresh process where the object generators, the view renderer and the evaluation
    modules cannot be imported: the planner needs only the cloud and the model."""
    np.save(tmp_path / "cloud.npy", novel_scene.cloud)
    code = f"""
import sys
for name in ("catgrasp_jax.perception.views", "catgrasp_jax.perception.evaluation", "catgrasp_jax.experiments",
             "catgrasp_jax.experiments.cases", "catgrasp_jax.experiments.scoring"):
    sys.modules[name] = None  # importing any of them now raises ImportError
import catgrasp_jax.objects as objects
import catgrasp_jax.objects.categories as categories


def forbidden(*args, **kwargs):
    raise RuntimeError("the planner called an object generator")


categories.GENERATORS = {{k: forbidden for k in categories.GENERATORS}}
categories.make_object = categories.default_set = objects.make_object = objects.default_set = forbidden
import numpy as np
from catgrasp_jax.data import default_model
from catgrasp_jax.planner import plan
p = plan(np.load({str(tmp_path / "cloud.npy")!r}), default_model("mug"), "top", backend="mujoco")
assert np.all(np.isfinite(p.pose)) and p.candidates[0].validated_on
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr[-2000:]
    for path in sorted((ROOT / "catgrasp_jax" / "planner").glob("*.py")):
        code_only = path.read_text().split('"""', 2)[2]  # the code after the module docstring
        for forbidden in ("experiments", "perception.views", "perception.evaluation", "make_object", "default_set"):
            assert forbidden not in code_only, (path.name, forbidden)


def test_plan_command_prints_the_table_and_writes_json_and_png(tmp_path, novel_scene, capsys):
    np.save(tmp_path / "cloud.npy", novel_scene.cloud)
    from catgrasp_jax.data import default_model_path

    args = [
        "plan",
        "--model",
        str(default_model_path("mug")),
        "--cloud",
        str(tmp_path / "cloud.npy"),
        "--task",
        "side",
        "--backend",
        "mujoco",
        "--json",
        str(tmp_path / "p.json"),
        "--png",
        str(tmp_path / "p.png"),
    ]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "chosen by" in out and "best single" in out
    assert out.startswith("planning task side with the mug model")  # said before the work (3ba32b7: silent)
    data = json.loads((tmp_path / "p.json").read_text())
    assert len(data["grasp"]["pose"]) == 6 and data["task"] == "side"
    assert (tmp_path / "p.png").stat().st_size > 20_000
    assert (
        main(["plan", "--model", str(tmp_path / "missing"), "--cloud", str(tmp_path / "cloud.npy"), "--task", "top"])
        == 2
    )


def test_lazy_validation_by_default_only_where_rounds_save_time(monkeypatch):
    """``lazy_validation=None``: rounds with C MuJoCo only when the trials outnumber its threads (a
    round of at most one trial per thread costs about one trial); never with a batched back end."""
    from catgrasp_jax.planner import candidates

    monkeypatch.setattr(candidates, "default_threads", lambda: 16)
    assert not candidates.lazy_by_default("mujoco", 9)  # a scene's trials in one round of 16 threads
    assert not candidates.lazy_by_default("mujoco", 16)
    assert candidates.lazy_by_default("mujoco", 17)
    assert not candidates.lazy_by_default("mjx", 10_000) and not candidates.lazy_by_default("warp", 10_000)
    monkeypatch.setattr(candidates, "default_threads", lambda: 2)
    assert candidates.lazy_by_default("mujoco", 3)  # this project's 2-core CI machine: lazy, as before


def test_lazy_validation_makes_eager_validations_choices_in_fewer_trials(mug_model, monkeypatch):
    """Lazy rounds, with or without a last round that takes the rest at once (``lazy_rounds``), choose
    what validating every candidate chooses (candidate, rule, pose, its stability) in no more trials:
    at the default threshold (each scene's best candidate holds: one round) and at one no candidate
    can pass (every unrejected candidate validated: rounds until done, or one round and the rest in a
    second call)."""
    from catgrasp_jax.sim.category import SimulatedCategory

    calls = []
    real = SimulatedCategory.run_trials

    def counted(self, poses, *args, **kwargs):
        calls.append(len(poses))
        return real(self, poses, *args, **kwargs)

    monkeypatch.setattr(SimulatedCategory, "run_trials", counted)
    clouds = [make_case(make_object("mug", 230 + k), seed=30 + k).cloud for k in range(3)]
    ways = {
        "eager": dict(lazy_validation=False),
        "lazy": dict(lazy_validation=True),
        "one round": dict(lazy_validation=True, lazy_rounds=1),
    }
    for threshold in (0.5, 1.01):
        settings = dict(backend="mujoco", trial=TrialConfig.quick(), workers=1, stability_threshold=threshold)
        plans, trials, rounds = {}, {}, {}
        for name, lazy in ways.items():
            calls.clear()
            plans[name] = plan_batch(clouds, mug_model, "side", **settings, **lazy)
            trials[name], rounds[name] = sum(calls), len(calls)
        for name in ("lazy", "one round"):
            for a, b in zip(plans["eager"], plans[name], strict=True):
                assert (b.chosen, b.rule, b.status) == (a.chosen, a.rule, a.status)
                np.testing.assert_allclose(b.pose, a.pose)
                assert b.candidates[b.chosen].stability == a.candidates[a.chosen].stability
            assert trials[name] <= trials["eager"]
        assert rounds["eager"] == 1 and rounds["one round"] <= 2
        if threshold > 1:
            assert all(p.rule == "most stable (none passed the threshold)" for p in plans["eager"])
            assert rounds["lazy"] > 2 and rounds["one round"] == 2
        else:
            assert trials["lazy"] < trials["eager"]
    with pytest.raises(CatgraspInputError, match="lazy_rounds"):
        PlannerConfig(lazy_rounds=0)


def test_trial_batch_reaches_the_batched_back_end_only(monkeypatch):
    """``PlannerConfig.trial_batch`` is ``max_batch`` of an MJX or Warp validation call, absent for C
    MuJoCo (which has no such option); a bad value is refused when the config is made."""
    from catgrasp_jax.planner import candidates
    from catgrasp_jax.planner.candidates import Checked

    for bad in (0, -4, 2.5, True):
        with pytest.raises(CatgraspInputError, match="trial_batch"):
            PlannerConfig(trial_batch=bad)
    seen = []

    class FakeSim:
        def run_trials(self, poses, **kwargs):
            seen.append((kwargs["backend"], {k: v for k, v in kwargs.items() if k == "max_batch"}))
            n = len(poses)
            return SimpleNamespace(outcome=np.zeros(n, int), epsilon=np.full(n, 0.1))

    row = Checked(np.zeros(6), 0.0, (0,), -1.0, 0, "", (0, 1))
    for backend, batch, want in (
        ("mjx", 8192, {"max_batch": 8192}),
        ("warp", 512, {"max_batch": 512}),
        ("mujoco", 8192, {}),
        ("warp", None, {}),
    ):
        monkeypatch.setattr(candidates, "resolve_backend", lambda *a, backend=backend: backend)
        config = PlannerConfig(trial_batch=batch, lazy_validation=False)
        fits = [[SimpleNamespace(pose=np.zeros(6))] * 2]
        candidates.validate([[row]], fits, np.array([[0.5, 0.5]]), FakeSim(), config)
        assert seen[-1] == (backend, want)


def test_the_plan_figure_shows_what_it_says(side_plan, novel_scene, mug_model):
    """On 3ba32b7: "colour = expected stability" without a colour bar, the registered models' points
    nearly invisible (alpha 0.35, size 1), candidates as short segments with no hand, "1 candidates"."""
    from matplotlib.collections import PathCollection

    from catgrasp_jax.plots.plan_figure import _plural, plan_figure

    fig = plan_figure(side_plan, novel_scene.cloud, mug_model)
    left, right, bar = fig.axes
    assert "expected stability" in bar.get_ylabel()
    models = [c for c in left.collections if isinstance(c, PathCollection)][1:]
    assert len(models) == 3 and all(c.get_alpha() >= 0.6 for c in models)
    hand = mug_model.compiled["simulated"].hand_shape(side_plan.spread)
    assert len(right.lines) >= len(hand.capsule_a) + 12 * len(hand.box_center)  # the open hand's outline
    for ax in (left, right):  # equal axes: a level table looks level
        spans = [np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())]
        assert np.allclose(spans, spans[0]) and np.allclose(ax.get_box_aspect(), ax.get_box_aspect()[0])
    assert _plural(1, "candidate") == "1 candidate" and _plural(3, "candidate") == "3 candidates"
    assert "candidates" in right.get_title() or "1 candidate " in right.get_title()


def test_jittered_validation_counts_each_model_by_its_mean_over_the_offsets(monkeypatch):
    """``validation_jitter``: five trials per model (nominal, ±x, ±y); a model's share is their mean
    success, φ-weighted; the candidate keeps the nominal outcomes; off, one trial per model."""
    from catgrasp_jax.planner import candidates
    from catgrasp_jax.planner.candidates import Checked
    from catgrasp_jax.sim.trial import FAILURE, SUCCESS

    for bad in (-0.001, 0.2):
        with pytest.raises(CatgraspInputError, match="validation_jitter"):
            PlannerConfig(validation_jitter=bad)
    seen = []

    class FakeSim:
        def run_trials(self, poses, **kwargs):
            seen.append(np.array(poses))
            # model 0 drops when the palm moves toward +x; model 1 holds only at the planned pose
            index = kwargs["object_index"]
            held = np.where(index == 0, poses[:, 0] <= 0.1 + 1e-9, np.abs(poses[:, :2] - [0.1, 0.2]).max(axis=1) < 1e-9)
            return SimpleNamespace(outcome=np.where(held, SUCCESS, FAILURE), epsilon=np.full(len(poses), 0.1))

    monkeypatch.setattr(candidates, "resolve_backend", lambda *a: "mujoco")
    pose = np.array([0.1, 0.2, 0.15, 0.0, 0.0, 0.0])
    row = Checked(pose, 0.0, (0,), -1.0, 0, "", np.array([0, 1]))
    fits = [[SimpleNamespace(pose=np.zeros(6))] * 2]
    weights = np.array([[0.75, 0.25]])
    plain = candidates.validate([[row]], fits, weights, FakeSim(), PlannerConfig(lazy_validation=False))[0][0]
    assert len(seen[-1]) == 2 and plain.stability == pytest.approx(1.0)
    config = PlannerConfig(lazy_validation=False, validation_jitter=0.004)
    jittered = candidates.validate([[row]], fits, weights, FakeSim(), config)[0][0]
    offsets = seen[-1][:, :2] - pose[:2]
    assert len(offsets) == 10 and np.allclose(np.sort(np.abs(offsets).max(axis=1)), [0.0] * 2 + [0.004] * 8)
    assert jittered.stability == pytest.approx(0.75 * 4 / 5 + 0.25 * 1 / 5)
    assert list(jittered.outcomes) == [SUCCESS, SUCCESS] and jittered.validated_on == (0, 1)
