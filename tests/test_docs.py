"""The documentation ships with the repository: docs/ exists, every relative link of the
Markdown files resolves inside the repository, the paper is cited by title, authors and
year, and no tracked file points outside the repository (notes that are not in it, a
machine's absolute paths)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: What no file of the repository may contain, each spelled in two pieces so this file does
#: not match itself: references to material outside the repository, and absolute paths of
#: the machines it was written on.
FORBIDDEN = tuple(
    a + b
    for a, b in (
        ("../sha", "red"),
        ("REFERENCE", ".md"),
        ("DESIGN", ".md"),
        ("/wo", "rk/"),
        ("/ho", "me/"),
        ("/Us", "ers/"),
    )
)

DOCS = (
    "README.md",
    "method.md",
    "authors-settings.md",
    "library-quirks.md",
    "departures.md",
    "learner-development.md",
)
PAPER = "Waypoint-Based Reinforcement Learning for Robot Manipulation Tasks"


def repository_files() -> list[Path]:
    """The files git tracks, and the new ones it does not ignore (about to be committed)."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=ROOT,
            capture_output=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError) as e:
        pytest.skip(f"not a git checkout ({e}): the file list comes from git")
    files = [ROOT / name for name in out.decode().split("\0") if name]
    return [f for f in files if f.is_file()]  # deleted but not yet committed: gone


def findings(path: Path) -> list[str]:
    """``file:line: text`` for every forbidden text in ``path``."""
    data = path.read_bytes()
    out = []
    for needle in FORBIDDEN:
        start = data.find(needle.encode())
        while start >= 0:
            line = data.count(b"\n", 0, start) + 1
            out.append(f"{path.name}:{line}: {needle}")
            start = data.find(needle.encode(), start + 1)
    return out


def test_no_file_points_outside_the_repository():
    files = repository_files()
    assert len(files) > 50  # the whole tree, not an empty listing
    assert ROOT / "README.md" in files and ROOT / "docs" / "method.md" in files
    hits = [hit for path in files for hit in findings(path)]
    assert not hits, "outside the repository:\n" + "\n".join(hits)


def test_the_search_finds_each_forbidden_text(tmp_path):
    sample = tmp_path / "sample.md"
    sample.write_text("intro\n" + "".join(f"see {needle}x for more\n" for needle in FORBIDDEN))
    assert findings(sample) == [f"sample.md:{i + 2}: {n}" for i, n in enumerate(FORBIDDEN)]


def test_the_docs_folder_holds_its_pages():
    for name in DOCS:
        text = (ROOT / "docs" / name).read_text()
        assert text.startswith("# ") and len(text) > 1000, name
    index = (ROOT / "docs" / "README.md").read_text()
    for name in DOCS[1:]:
        assert f"]({name})" in index, name


def markdown_files() -> list[Path]:
    return [ROOT / "README.md", *(ROOT / "docs" / n for n in DOCS)]


@pytest.mark.parametrize("path", markdown_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves_inside_the_repository(path):
    text = path.read_text()
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    relative = [t for t in links if not re.match(r"[a-z]+:", t) and not t.startswith("#")]
    for target in relative:
        resolved = (path.parent / target.split("#")[0]).resolve()
        assert resolved.is_relative_to(ROOT), f"{target} leaves the repository"
        assert resolved.exists(), f"{path.name}: {target} does not exist"


def test_the_paper_is_cited_by_title_authors_and_year():
    for path in (
        ROOT / "README.md",
        ROOT / "docs" / "README.md",
        ROOT / "waypoint_rl" / "__init__.py",
    ):
        text = " ".join(path.read_text().split())  # line breaks as spaces
        for part in (PAPER, "Mehta", "Habibian", "Losey", "2024"):
            assert part in text, (str(path.relative_to(ROOT)), part)
