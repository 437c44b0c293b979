"""The README and its pages cite a committed file for every number and figure: each cited path
must exist, or a table would point at nothing (a results file renamed, a run directory cited)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FILE = r"(?:results|figures)/[\w./-]+\.(?:json|md|toml|sh|py|png)"
# `docs/results/x.json` anywhere, or a link target relative to the page's folder; a bare
# `figures/x.png` names a file of a run directory, not of the repository
CITED = re.compile(rf"(?<![\w/])docs/({FILE})|\]\(({FILE})\)")


def cited_paths(page: Path) -> set[Path]:
    return {
        (ROOT / "docs" / in_docs if in_docs else page.parent / linked).resolve()
        for in_docs, linked in CITED.findall(page.read_text(encoding="utf-8"))
    }


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_every_cited_results_file_and_figure_is_committed(page: Path) -> None:
    missing = sorted(str(p.relative_to(ROOT)) for p in cited_paths(page) if not p.exists())
    assert not missing, f"{page.name} cites files that do not exist: {missing}"


def test_the_readme_cites_results_files() -> None:
    """The check above is not vacuous: the README's tables name their summary files."""
    assert len(cited_paths(ROOT / "README.md")) >= 20


def test_a_missing_file_is_found(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text("see `docs/results/no_such.json` and [it](figures/no_such.png)")
    assert {p.exists() for p in cited_paths(page)} == {False}
    assert len(cited_paths(page)) == 2
