"""One parser of built HTML for the tests that check a page works offline: report.html
(tests/cli/test_cli_report.py) and the docs site (tests/docs/test_docs_site.py)."""

from __future__ import annotations

import re
from html.parser import HTMLParser

#: How a URL that leaves the machine starts (``//host`` is protocol-relative).
REMOTE = ("http:", "https:", "//")
#: Tags whose URL attributes the browser loads when the page opens (not ``<a href>``).
LOADING = {"link", "script", "img", "source", "iframe", "embed", "object", "audio", "video"}
_CSS_URL = re.compile(r"""url\(\s*['"]?([^'")\s]+)|@import\s+['"]([^'"]+)""", re.I)


class Page(HTMLParser):
    """What a test needs of one HTML page.

    ``remote`` is True when a ``link``, ``script`` or ``img`` (or another tag in
    :data:`LOADING`) names a URL off the machine; ``loads`` lists ``(tag, url)`` of what the
    page loads, ``hrefs`` the targets of its ``<a>``, ``ids`` every id and anchor name.
    """

    def __init__(self):
        super().__init__()
        self.images, self.sources, self.headings = set(), [], []
        self.tables = self.scripts = 0
        self.remote = False
        self.text = ""
        self.title = ""
        self.ids: set[str] = set()
        self.hrefs: list[str] = []
        self.loads: list[tuple[str, str]] = []
        self.styles: list[str] = []
        self._in = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.add(a.get("alt"))
            self.sources.append(a.get("src", ""))
        if tag == "table":
            self.tables += 1
        if tag == "script":
            self.scripts += 1
        for key in ("id", "name") if tag == "a" else ("id",):
            if a.get(key):
                self.ids.add(a[key])
        if tag == "a" and a.get("href") is not None:
            self.hrefs.append(a["href"])
        if tag in LOADING:
            for key in ("src", "href", "data", "poster", "srcset"):
                if a.get(key):
                    self.loads.append((tag, a[key]))
            if any(str(v).startswith(REMOTE) for v in a.values()):
                self.remote = True
        if a.get("style"):
            self.styles.append(a["style"])
        self._in = tag

    def handle_data(self, data):
        if self._in == "h2":
            self.headings.append(data)
        if self._in == "title":
            self.title += data
        if self._in == "style":
            self.styles.append(data)
        self.text += data


def parse(text: str) -> Page:
    """Parse one HTML page."""
    p = Page()
    p.feed(text)
    p.close()
    return p


def css_urls(css: str) -> list[str]:
    """Every ``url(...)`` and ``@import`` target of a style sheet or a style attribute."""
    return [a or b for a, b in _CSS_URL.findall(css)]
