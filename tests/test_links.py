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


def broken_links(doc: Path, root: Path) -> list[str]:
    """The relative link targets of `doc` that name no file or directory inside `root`."""
    missing = []
    for target in relative_links(doc.read_text(encoding="utf-8")):
        path = (doc.parent / unquote(target.split("#", 1)[0])).resolve()
        if not path.exists() or root.resolve() not in (path, *path.parents):
            missing.append(target)
    return missing


def test_a_broken_link_is_reported_and_a_good_one_is_not(tmp_path):
    """A synthetic repository: links that resolve (a file, a directory, an anchor of a file,
    an escaped space, one level up, a title) pass; a missing file, a moved figure, a link
    that leaves the repository and a link written with a typo are reported; URLs, anchors of
    the page and links shown as code are not links to check."""
    root = tmp_path / "repo"
    (root / "reports" / "figures").mkdir(parents=True)
    (root / "reports" / "figures" / "fig 1.png").write_bytes(b"")
    (root / "reports" / "table1.md").write_text("")
    (tmp_path / "outside.md").write_text("")
    doc = root / "reports" / "FINDINGS.md"
    doc.write_text(
        "[t](table1.md) [t](table1.md#case-1) [d](figures/) ![f](figures/fig%201.png) [r](../reports/table1.md)\n"
        '[t](table1.md "the table") [u](https://example.org/x.md) [a](#section) `[c](nowhere.md)`\n'
        "```\n[c](nowhere.md)\n```\n"
        "[gone](table2.md) ![moved](fig1.png) [out](../../outside.md) [typo](tabel1.md#case-1)\n")
    assert broken_links(doc, root) == ["table2.md", "fig1.png", "../../outside.md", "tabel1.md#case-1"]


@pytest.mark.parametrize("doc", DOCUMENTS, ids=lambda p: p.relative_to(REPO).as_posix())
def test_every_relative_link_resolves(doc: Path):
    missing = broken_links(doc, REPO)
    assert not missing, f"{doc.relative_to(REPO)}: links that resolve to nothing in the repository: {missing}"
