"""The README is a landing page: short, with the two set-up commands, and links that resolve."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

#: Markdown links and images, ``[text](target)``; the target up to the closing parenthesis.
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def code_blocks(text: str) -> list[str]:
    """The bodies of the fenced code blocks of a Markdown text."""
    return re.findall(r"^```[^\n]*\n(.*?)^```", text, re.S | re.M)


def relative_links(text: str) -> list[str]:
    """Link targets that are not URLs (no scheme) and not same-page anchors."""
    out = []
    for target in LINK.findall(text):
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue
        out.append(target)
    return out


def heading_anchors(text: str) -> set[str]:
    """GitHub's (and myst's) anchors of the headings of a Markdown text, outside code blocks."""
    anchors, fence = set(), False
    for line in text.splitlines():
        if line.startswith("```"):
            fence = not fence
        elif not fence and re.match(r"#{1,6} ", line):
            title = line.lstrip("#").strip().replace("`", "").lower()
            anchors.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return anchors


def test_the_readme_is_at_most_200_lines():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= 200, f"README.md has {n} lines; the landing page keeps at most 200"


@pytest.mark.parametrize("command", ["make demo", "make test"])
def test_the_readme_has_the_set_up_command_in_a_code_block(command):
    blocks = code_blocks(README.read_text(encoding="utf-8"))
    assert any(re.search(rf"^{command}\b", b, re.M) for b in blocks), command


def test_every_relative_link_of_the_readme_points_to_a_file_of_the_repository():
    text = README.read_text(encoding="utf-8")
    links = relative_links(text)
    assert links, "the README links into the docs"
    missing = [t for t in links if not (ROOT / t.split("#", 1)[0]).is_file()]
    assert not missing, f"README.md links to files that do not exist: {missing}"


def test_every_anchor_the_readme_links_to_is_a_heading_of_its_page():
    broken = []
    for target in relative_links(README.read_text(encoding="utf-8")):
        path, _, anchor = target.partition("#")
        if anchor and path.endswith(".md"):
            page = (ROOT / path).read_text(encoding="utf-8")
            if anchor not in heading_anchors(page):
                broken.append(target)
    assert not broken, f"README.md links to headings that do not exist: {broken}"


def test_the_helpers_see_what_they_should():
    text = "see [a](docs/a.md#x), [b](https://e.org), [c](#here), ![d](docs/_static/d.png)\n"
    assert relative_links(text) == ["docs/a.md#x", "docs/_static/d.png"]
    assert code_blocks("x\n```bash\nmake demo\n```\n") == ["make demo\n"]
    assert heading_anchors("# The test suite: latest `x` figures\n```\n# not\n```\n") == {
        "the-test-suite-latest-x-figures"
    }
