"""Shared test settings and the objects several test files use, built once per test session.

* JAX runs float32 on the CPU; hypothesis is kept quick and deterministic.
* JAX's persistent compilation cache is on (``JAX_COMPILATION_CACHE_DIR``, default the ``catgrasp``
  command's own ``~/.cache/catgrasp-jax/jax``; every program, whatever its compile time), so a second
  run of the suite, and the CLI and notebook subprocesses, load the MJX and solver programs instead of
  compiling them again. Set ``JAX_COMPILATION_CACHE_DIR`` to another folder (or an empty one) to
  measure a cold run.
* The session fixtures below hold one trial setup per object: a setup keeps what MJX, Warp and the
  clearance check compiled for it (``TrialSetup.compiled``), so every test file that uses the same
  mug reuses those programs instead of compiling its own.
* The planner's stage notices are off (``CATGRASP_QUIET``): tests check one-line errors on stderr.

Markers: ``slow`` marks a test that compiles an MJX or Warp trial program, trains, plans many scenes
or runs a notebook or an experiment (over about 10 s on a 2-core CPU); ``make test-fast`` runs the
rest (``-m "not slow"``), ``make test`` runs everything.
"""

import os
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path.home() / ".cache" / "catgrasp-jax" / "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("CATGRASP_QUIET", "1")

import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True)
settings.load_profile("ci")


#: Two mugs of fixed shape for the physics tests, whatever the generator's ranges: a flaring 70 mm
#: mug, 90 mm tall, with a 5.3 mm wall, and a slightly narrowing 85 mm one, 82 mm tall.
TEST_MUGS = {
    0: dict(
        radius=0.0348,
        taper=0.0926,
        height=0.09,
        wall=0.0053,
        handle_span=0.489,
        handle_reach=0.0293,
        handle_radius=0.0058,
        handle_tilt=-0.2397,
    ),
    2: dict(
        radius=0.0423,
        taper=-0.0458,
        height=0.0821,
        wall=0.0041,
        handle_span=0.7023,
        handle_reach=0.0256,
        handle_radius=0.0072,
        handle_tilt=-0.1033,
    ),
}


@pytest.fixture(scope="session")
def mug_scene():
    """The trial setup of test mug 0 (one per session: its compiled programs are shared)."""
    from catgrasp_jax.objects.mug import make_mug
    from catgrasp_jax.sim.setup import build_setup

    return build_setup(make_mug(0, **TEST_MUGS[0]))


@pytest.fixture(scope="session")
def mug2_scene():
    """The trial setup of test mug 2 (slightly narrowing to the top)."""
    from catgrasp_jax.objects.mug import make_mug
    from catgrasp_jax.sim.setup import build_setup

    return build_setup(make_mug(2, **TEST_MUGS[2]))


@pytest.fixture(scope="session")
def mug_pair(mug_scene, mug2_scene):
    """Two mugs of the category (one MJX or Warp batch swaps their fields)."""
    return [mug_scene, mug2_scene]


@pytest.fixture(scope="session")
def bottle_scene():
    """The trial setup of default bottle 0 (another collision topology than the mugs')."""
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.sim.setup import build_setup

    return build_setup(make_object("bottle", 0))


@pytest.fixture(scope="session")
def mug_model():
    """The shipped default mug model (one per session: its trial setups and programs are shared)."""
    from catgrasp_jax.data import default_model

    return default_model("mug")
