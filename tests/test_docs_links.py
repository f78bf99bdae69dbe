"""Every relative link and image of the README and the docs points at a file that exists, and
every `#anchor` into a Markdown file at one of its headings (GitHub's heading ids)."""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted(
    [ROOT / "README.md", ROOT / "benchmarks" / "README.md", *(ROOT / "docs").rglob("*.md")]
)
#: `[text](target)` and `![alt](target)`; the target ends at the first space or `)`.
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.DOTALL | re.MULTILINE)
INLINE_CODE = re.compile(r"`[^`\n]*`")
COMMENT = re.compile(r"<!--.*?-->", re.DOTALL)


def prose(text: str) -> str:
    """The text without code blocks, inline code and HTML comments (links there are examples)."""
    return INLINE_CODE.sub("", FENCE.sub("", COMMENT.sub("", text)))


def links(page: Path) -> list[str]:
    """The relative targets of a page's links and images, in order (web and mail links left out)."""
    targets = LINK.findall(prose(page.read_text(encoding="utf-8")))
    return [t for t in targets if not re.match(r"^[a-z][a-z0-9+.-]*:", t, re.IGNORECASE)]


def slug(heading: str) -> str:
    """GitHub's id of a heading: lower case, punctuation dropped, each space a hyphen."""
    text = re.sub(r"<[^>]+>", "", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    """Every heading id of a Markdown page, numbered as GitHub numbers repeats (-1, -2, ...)."""
    seen: dict[str, int] = {}
    out = set()
    for line in FENCE.sub("", page.read_text(encoding="utf-8")).splitlines():
        match = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if match:
            base = slug(match.group(1))
            count = seen.get(base, 0)
            seen[base] = count + 1
            out.add(base if count == 0 else f"{base}-{count}")
    return out


def test_the_pages_are_found():
    """The pages this test reads exist and hold links (a broken pattern would pass vacuously)."""
    assert ROOT / "README.md" in PAGES and len(PAGES) > 5
    assert len(links(ROOT / "README.md")) >= 10


def test_slugs_follow_github():
    """Headings of these docs, with the ids GitHub gives them."""
    assert slug("Reproducing the paper (`morpho reproduce`)") == (
        "reproducing-the-paper-morpho-reproduce"
    )
    assert slug(
        "`morpho bench fitness` — fitness against the converged reference, on the real"
    ) == ("morpho-bench-fitness--fitness-against-the-converged-reference-on-the-real")
    assert slug("Contact model: rigid, unilateral, Coulomb — solved exactly per mass") == (
        "contact-model-rigid-unilateral-coulomb--solved-exactly-per-mass"
    )


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_exists(page: Path):
    broken = []
    for target in links(page):
        path, _, anchor = unquote(target).partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(f"{target}: no such file")
        elif anchor and file.suffix == ".md" and anchor not in anchors(file):
            broken.append(f"{target}: no heading #{anchor} in {file.relative_to(ROOT)}")
    assert not broken, f"{page.relative_to(ROOT)}: " + "; ".join(broken)
