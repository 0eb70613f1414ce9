"""Long work says so, and a stage's compile time is reported as compile time, not as the stage's work."""

import time

import jax
import jax.numpy as jnp
import pytest

from catgrasp_jax import progress


@pytest.fixture
def notices():
    previous = progress.set_notices(True)  # the test suite runs quiet (conftest)
    yield
    progress.set_notices(previous)


def _fresh_program():
    """A jitted function no other test has compiled (a new closure each call)."""
    k = time.perf_counter_ns()

    @jax.jit
    def f(x):
        for i in range(300):
            x = jnp.sin(x) * 1.001 + (k % 7 + i)
        return x

    return f


def test_a_stage_keeps_the_compile_apart_from_the_work():
    """On 3ba32b7 a fresh process's compile was reported as 'optimisation 3-12 s' for a 5 ms solve."""
    f = _fresh_program()
    timings: dict[str, float] = {}
    with progress.stage("optimisation", timings):
        f(jnp.ones(3)).block_until_ready()
    first = dict(timings)
    assert first["compile"] > 0.0 and first["optimisation"] >= 0.0
    assert first["compile"] > first["optimisation"]  # the first call is nearly all compile
    with progress.stage("optimisation", timings):
        f(jnp.ones(3)).block_until_ready()  # compiled: no new compile seconds
    assert timings["compile"] == pytest.approx(first["compile"], abs=1e-3)
    assert progress.compile_seconds() >= first["compile"] and not progress.compiling()


def test_a_long_stage_says_so_and_a_short_one_stays_quiet(notices, capsys):
    with progress.stage("quick", notice_after=5.0):
        pass
    assert capsys.readouterr().err == ""
    with progress.stage("registration", notice_after=0.05):
        time.sleep(0.3)
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "catgrasp: registration ..." and err[1].startswith("catgrasp: registration done in 0.")
    f = _fresh_program()
    with progress.stage("validation", notice_after=0.0):
        time.sleep(0.05)
        f(jnp.ones(3)).block_until_ready()
    err = capsys.readouterr().err
    assert "compiling, first run" in err or "s compiling)" in err
    progress.set_notices(False)
    with progress.stage("silent", notice_after=0.0):
        time.sleep(0.05)
    assert capsys.readouterr().err == ""


def test_the_planner_says_what_it_is_doing(notices, capsys, monkeypatch, mug_model):
    """On 3ba32b7 the first plan() in a process compiled for 18 s without a word."""
    from catgrasp_jax.experiments.cases import make_case
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.planner import plan

    monkeypatch.setattr(progress, "NOTICE_AFTER", 0.0)  # every stage counts as long here
    case = make_case(make_object("mug", 205), seed=1)
    p = plan(case.cloud, mug_model, "side", validate=False)
    err = capsys.readouterr().err
    for name in ("registration", "optimisation", "checks"):
        assert f"catgrasp: {name} ..." in err and f"catgrasp: {name} done in" in err
    assert "compile" in p.timings and p.timings["optimisation"] >= 0.0
