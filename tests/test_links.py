"""Every relative link of the committed documents resolves to a file or directory of the repository."""
from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote

import pytest

from conftest import REPO

DOCUMENTS = sorted([REPO / "README.md", *(REPO / "reports").glob("*.md"), *(REPO / "reports").glob("*/*.md"),
                    *(REPO / "docs").glob("*.md")])
# [text](target) and ![alt](target); the target ends at the first space (an optional "title")
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
EXTERNAL = re.compile(r"^([a-z][a-z0-9+.-]*:|#)", re.IGNORECASE)  # http:, mailto:, an anchor of the page


def relative_links(text: str) -> list[str]:
    """The link targets of a Markdown text that name a path (no URL, no bare anchor), outside code."""
    text = re.sub(r"```.*?```", "", text, flags=re.S)  # code blocks show commands, not links
    text = re.sub(r"`[^`\n]*`", "", text)
    return [m.group(1) for m in LINK.finditer(text) if not EXTERNAL.match(m.group(1))]


def test_the_link_pattern_finds_what_it_should():
    text = "[a](b.md) ![c](d/e.png) [f](https://x.org/g) [h](#i) [j](k.md#l) `[m](n.md)`\n```\n[o](p.md)\n```"
    assert relative_links(text) == ["b.md", "d/e.png", "k.md#l"]


@pytest.mark.parametrize("doc", DOCUMENTS, ids=lambda p: p.relative_to(REPO).as_posix())
def test_every_relative_link_resolves(doc: Path):
    missing = []
    for target in relative_links(doc.read_text(encoding="utf-8")):
        path = (doc.parent / unquote(target.split("#", 1)[0])).resolve()
        if not path.exists() or REPO.resolve() not in (path, *path.parents):
            missing.append(target)
    assert not missing, f"{doc.relative_to(REPO)}: links that resolve to nothing in the repository: {missing}"
