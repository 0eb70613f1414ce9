"""The docs state what is true now: short pages, the README's figures made from the result files,
every file they point to present, nothing pointing outside the repository."""

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Names of design files outside the repository, which no page or source may point to.
OUTSIDE = ("DESIGN" + ".md", ".." + "/shared")
PAGES = [
    ROOT / "README.md",
    ROOT / "benchmarks" / "README.md",
    ROOT / "CHANGELOG.md",
    *sorted((ROOT / "docs").glob("*.md")),
]


def _headline():
    spec = importlib.util.spec_from_file_location("headline", ROOT / "benchmarks" / "headline.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up
    spec.loader.exec_module(module)
    return module


def test_the_readmes_are_guides_not_lab_notebooks():
    """On 3ba32b7: README.md 567 lines, benchmarks/README.md 766 with 22 dates and "before" 37 times."""
    for page in (ROOT / "README.md", ROOT / "benchmarks" / "README.md"):
        text = page.read_text()
        assert len(text.splitlines()) <= 300, page
        assert len(re.findall(r"\b2026-\d\d-\d\d\b", text)) == 0, page  # dates live in the result files
        assert len(re.findall(r"\bbefore\b", text)) <= 3, page
    assert (ROOT / "CHANGELOG.md").exists()


def test_the_readme_figures_are_the_result_files_figures():
    """The README's headline table is what benchmarks/headline.py makes of benchmarks/results/ now."""
    headline = _headline()
    readme = (ROOT / "README.md").read_text()
    body = readme.split(headline.START, 1)[1].split(headline.END, 1)[0].strip()
    assert body == headline.table().strip(), "run `make headline`"
    assert "(not measured" not in body
    for row in headline.ROWS:
        assert (headline.RESULTS / row.file).exists(), row.file


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_every_file_a_page_points_to_exists_and_none_lies_outside(page):
    text = page.read_text()
    assert not any(name in text for name in OUTSIDE)
    for target in re.findall(r"\]\(([^)#\s]+)\)", text):  # markdown links and images
        if target.startswith(("http://", "https://")):
            continue
        assert (page.parent / target).exists(), f"{page.name} links {target}"


def test_no_source_file_points_to_a_design_file_outside_the_repository():
    for path in [
        *(ROOT / "catgrasp_jax").rglob("*.py"),
        *(ROOT / "benchmarks").glob("*.py"),
        *(ROOT / "tests").glob("*.py"),
    ]:
        text = path.read_text()
        assert not any(name in text for name in OUTSIDE), path
