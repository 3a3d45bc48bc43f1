"""The README stays a short entry page whose links into docs/ resolve, and the repo stands alone."""

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# The project folder next to the checkout, spelt so that this file does not contain it.
OUTSIDE = "../" + "shared"
LINK = re.compile(r"\]\(([^)\s]+)\)")


def slug(heading: str) -> str:
    """GitHub's anchor for a markdown heading."""
    text = re.sub(r"[^\w\s-]", "", heading.strip().lower())
    return re.sub(r"\s", "-", text)


def anchors(path: Path) -> set[str]:
    return {slug(line.lstrip("#")) for line in path.read_text().splitlines() if line.startswith("#")}


def broken_links(page: Path) -> list[str]:
    broken = []
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+://", target):
            continue
        file, _, anchor = target.partition("#")
        path = (page.parent / file).resolve() if file else page
        if not path.exists() or (anchor and path.is_file() and anchor not in anchors(path)):
            broken.append(target)
    return broken


def test_readme_is_short_and_every_link_of_readme_and_docs_resolves():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    assert {p.name for p in pages} >= {
        "README.md",
        "method.md",
        "commands.md",
        "experiments.md",
        "testing.md",
    }
    assert {str(p.relative_to(ROOT)): broken_links(p) for p in pages} == {
        str(p.relative_to(ROOT)): [] for p in pages
    }


def test_link_check_catches_a_missing_file_and_a_missing_anchor(tmp_path):
    (tmp_path / "a.md").write_text("# Title\n\n[ok](a.md#title) [gone](b.md) [no anchor](a.md#other)\n")
    assert broken_links(tmp_path / "a.md") == ["b.md", "a.md#other"]


def test_nothing_tracked_refers_outside_the_repository():
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    outside = [
        name
        for name in tracked.split()
        if Path(name).suffix in {".py", ".md", ".sh", ".yaml", ".toml"}
        and OUTSIDE in (ROOT / name).read_text(errors="replace")
    ]
    assert outside == []
