"""What a new user meets first: the pins that must agree, the public names the docs promise, imports
that leave the caller's matplotlib alone, and a CLI made of small per-command parts."""

import inspect
import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _pins(requirements: list[str]) -> dict[tuple[str, str], str]:
    """(name with extras, python marker or "") -> pinned version."""
    out = {}
    for line in requirements:
        spec, _, marker = line.partition(";")
        name, _, ver = spec.strip().partition("==")
        out[(name.strip(), marker.strip())] = ver.strip()
    return out


def test_the_gpu_extra_pins_jax_and_its_cuda_plugin_to_the_same_version():
    """On 3ba32b7 the README's GPU line (`pip install -U 'jax[cuda13]'` then `pip install -e '.[warp]'`)
    put jax 0.10.2 back over a 0.11.2 CUDA plugin; the `gpu` extra is one line with one JAX version."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    base, extras = _pins(project["dependencies"]), project["optional-dependencies"]
    gpu = _pins(extras["gpu"])
    for marker in ("python_version < '3.12'", "python_version >= '3.12'"):
        assert base[("jax", marker)] == base[("jaxlib", marker)] == gpu[("jax[cuda13]", marker)], marker
    assert base[("mujoco", "")] == base[("mujoco-mjx", "")]
    lines = extras["gpu"] + extras["warp"] + extras["dev"]
    warp = [r.split("==")[1].split(";")[0].strip() for r in lines if "warp-lang" in r]
    assert len(warp) == 3 and len(set(warp)) == 1, warp
    readme = (ROOT / "README.md").read_text()
    assert "pip install -e '.[gpu]'" in readme and "pip install -U 'jax[cuda13]'" not in readme


def test_training_exports_what_the_readme_names():
    import catgrasp_jax.training as training
    from catgrasp_jax.training.train import train_category

    assert training.train_category is train_category and "train_category" in training.__all__


def test_importing_the_library_leaves_matplotlibs_backend_alone():
    """On 3ba32b7 three modules called matplotlib.use("Agg") on import, overriding a notebook's backend."""
    code = (
        "import matplotlib; matplotlib.use('svg')\n"
        "import catgrasp_jax.plots.plan_figure, catgrasp_jax.robot.figure, catgrasp_jax.experiments.report\n"
        "import catgrasp_jax.sim.render, catgrasp_jax.training.inspect, catgrasp_jax.apps.landscape_study\n"
        "print(matplotlib.get_backend())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    assert out.stdout.strip() == "svg"
    sources = "".join(p.read_text() for p in (ROOT / "catgrasp_jax").rglob("*.py"))
    assert "matplotlib.use(" not in sources and "import matplotlib.pyplot" not in sources


def test_every_error_of_bad_input_is_a_catgrasp_input_error():
    """The documented contract: bad input raises CatgraspInputError (a ValueError; a missing file's also a
    FileNotFoundError), never a plain ValueError or FileNotFoundError (21 of those on 3ba32b7)."""
    plain = re.compile(r"raise (ValueError|FileNotFoundError|TypeError|KeyError)\(")
    offenders = [
        f"{p.relative_to(ROOT)}:{n}"
        for p in (ROOT / "catgrasp_jax").rglob("*.py")
        for n, line in enumerate(p.read_text().splitlines(), 1)
        if plain.search(line)
    ]
    assert offenders == []
    from catgrasp_jax.errors import CatgraspFileNotFoundError, CatgraspInputError

    assert issubclass(CatgraspFileNotFoundError, CatgraspInputError) and issubclass(
        CatgraspFileNotFoundError, FileNotFoundError
    )


def test_the_cli_is_built_from_one_small_function_per_command():
    """On 3ba32b7 `cli.build_parser` was one 176-line function."""
    from catgrasp_jax import cli

    sizes = {f.__name__: len(inspect.getsource(f).splitlines()) for f in (cli.build_parser, *cli.COMMANDS)}
    assert max(sizes.values()) <= 60, sizes
    names = set(cli.build_parser()._subparsers._group_actions[0].choices)
    assert names == {"demo", "landscape", "plan", "serve", "batch", "experiment", "render", "train", "inspect"}
    # experiment results go to an ignored folder unless told (on 3ba32b7: over the committed results)
    assert cli.build_parser().parse_args(["experiment", "loo_mug"]).out == "out/experiments"
    assert cli.build_parser().parse_args(["render", "--up", "y"]).up == "y"
