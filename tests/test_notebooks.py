"""The notebooks run top to bottom (small sizes) and their committed copies show pictures."""

import os
import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs_top_to_bottom(path, monkeypatch):
    from nbclient import NotebookClient

    monkeypatch.setenv("CATGRASP_NOTEBOOK_SMALL", "1")
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    # the kernel is this interpreter (the venv's), whatever PATH says
    monkeypatch.setenv("PATH", os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", ""))
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    assert os.environ.get("CATGRASP_NOTEBOOK_SMALL") == "1"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_committed_notebook_shows_its_pictures(path):
    nb = nbformat.read(path, as_version=4)
    images = [
        o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if "image/png" in o.get("data", {})
    ]
    assert len(images) >= 3, "run `make notebooks` to store the outputs"


def test_building_the_notebooks_leaves_the_committed_copies_alone(tmp_path):
    """``make notebooks`` writes to the ignored notebooks/out/ (on 3ba32b7 it rewrote the tracked
    notebooks); ``--out`` picks another folder."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("build_notebooks", ROOT / "notebooks" / "build_notebooks.py")
    build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build)
    name = NOTEBOOKS[0].name
    committed = NOTEBOOKS[0].read_bytes()
    assert build.main(["--only", name]) == 0
    assert NOTEBOOKS[0].read_bytes() == committed
    written = nbformat.read(build.DEFAULT_OUT / name, as_version=4)
    assert build.DEFAULT_OUT == ROOT / "notebooks" / "out" and len(written.cells) > 3
    assert build.main(["--only", name, "--out", str(tmp_path)]) == 0 and (tmp_path / name).exists()
