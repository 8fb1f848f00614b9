"""The built docs site (``make docs`` -> docs/_build/html): every internal link resolves, no
page loads anything from the network, every public name has a page, and chromium renders the
index where it is installed.  Skipped when the site is not built; ``make docs-check`` (run
by .ci/run after ``make docs``) runs these tests on the fresh build."""

from __future__ import annotations

import shutil
import subprocess
from functools import cache
from pathlib import Path
from urllib.parse import unquote, urldefrag, urlsplit

import pytest

import slipbench
import slipbench.api
from slipbench.config.reference import rows

from ..conftest import ROOT
from ..html_page import REMOTE, css_urls, parse

SITE = ROOT / "docs" / "_build" / "html"
pytestmark = pytest.mark.skipif(
    not (SITE / "index.html").exists(), reason="the docs are not built (make docs)"
)
#: URL schemes that are no file of the site and load nothing when the page opens.
_NOT_FILES = ("mailto:", "javascript:", "data:", "tel:")


def _pages(site: Path = SITE) -> list[Path]:
    # _static holds the theme's assets (one is a Jinja macro file named .html), no pages
    return sorted(p for p in site.rglob("*.html") if "_static" not in p.relative_to(site).parts)


@cache
def _page(path: Path):
    return parse(path.read_text(encoding="utf-8"))


def _target(page: Path, url: str) -> tuple[Path, str] | None:
    """The file and fragment a site-internal URL of ``page`` points to; None if external."""
    if url.startswith(REMOTE) or url.startswith(_NOT_FILES) or urlsplit(url).scheme:
        return None
    path, fragment = urldefrag(url)
    path = urlsplit(path).path
    target = page if not path else (page.parent / unquote(path)).resolve()
    if target.is_dir():
        target = target / "index.html"
    return target, unquote(fragment)


def _broken(site: Path) -> list[str]:
    """Every ``<a href>`` and loaded URL of the site's pages that names a missing file or id."""
    broken = []
    for page in _pages(site):
        parsed = _page(page)
        for url in parsed.hrefs + [u for _, u in parsed.loads]:
            hit = _target(page, url)
            if hit is None:
                continue
            target, fragment = hit
            where = f"{page.relative_to(site)}: {url}"
            if site.resolve() not in target.parents:
                broken.append(f"{where} (outside the site)")
            elif not target.is_file():
                broken.append(f"{where} (no file {target.relative_to(site.resolve())})")
            elif fragment and target.suffix == ".html" and fragment not in _page(target).ids:
                broken.append(f"{where} (no id {fragment!r})")
    return broken


def _remote(site: Path) -> list[str]:
    """What the site's pages and style sheets would load from the network."""
    remote = []
    for page in _pages(site):
        parsed, name = _page(page), page.relative_to(site)
        if parsed.remote:
            remote.append(f"{name}: {[u for _, u in parsed.loads if u.startswith(REMOTE)]}")
        for style in parsed.styles:
            remote += [f"{name}: {u}" for u in css_urls(style) if u.startswith(REMOTE)]
    for css in sorted(site.rglob("*.css")):
        text = css.read_text(encoding="utf-8", errors="replace")
        remote += [f"{css.relative_to(site)}: {u}" for u in css_urls(text) if u.startswith(REMOTE)]
    return remote


def test_the_site_has_its_pages():
    names = {p.relative_to(SITE).as_posix() for p in _pages()}
    for page in (
        "index.html",
        "getting-started.html",
        "guide/index.html",
        "auto_examples/index.html",
        "api/index.html",
        "reference/configuration.html",
        "architecture.html",
    ):
        assert page in names, page


def test_every_internal_link_and_anchor_resolves():
    broken = _broken(SITE)
    assert not broken, "\n".join(broken)


def test_no_page_loads_anything_from_the_network():
    remote = _remote(SITE)
    assert not remote, "\n".join(remote)


def test_the_checks_catch_a_broken_link_a_missing_anchor_and_a_cdn(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "index.html").write_text(
        '<a href="sub/a.html#here">ok</a> <a href="#top" id="top">self</a>'
        '<a href="https://example.org/">an external link loads nothing</a>'
        '<a href="sub/gone.html">gone</a> <a href="sub/a.html#nowhere">no anchor</a>'
        '<img src="../outside.png">'
    )
    (tmp_path / "sub" / "a.html").write_text(
        '<h1 id="here">A</h1><link rel="stylesheet" href="https://cdn.example/x.css">'
        '<div style="background: url(//cdn.example/y.png)"></div>'
    )
    (tmp_path / "sub" / "s.css").write_text("@import 'https://fonts.example/f.css';")
    broken = _broken(tmp_path)
    assert len(broken) == 3
    assert any("sub/gone.html" in b for b in broken)
    assert any("'nowhere'" in b for b in broken)
    assert any("outside the site" in b for b in broken)
    remote = _remote(tmp_path)
    assert any("cdn.example/x.css" in r for r in remote)
    assert any("//cdn.example/y.png" in r for r in remote)
    assert any("fonts.example/f.css" in r for r in remote)
    assert not parse('<script src="_static/x.js"></script>').remote


def test_every_public_name_has_a_page():
    generated = SITE / "api" / "generated"
    missing = [
        f"slipbench.{n}"
        for n in slipbench.__all__[1:]
        if not (generated / f"slipbench.{n}.html").is_file()
    ]
    missing += [
        f"slipbench.api.{n}"
        for n in slipbench.api.__all__
        if not (generated / f"slipbench.api.{n}.html").is_file()
    ]
    assert not missing


def test_the_configuration_reference_lists_every_key():
    text = _page(SITE / "reference" / "configuration.html").text
    missing = [r.key for r in rows() if r.key not in text]
    assert not missing
    assert "simulation.noise.slip_error_bound" in text


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed on this machine")
def test_chromium_renders_the_index_offline(tmp_path):
    # every request off the machine goes to a closed local port: the page must not need one
    out = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            f"--user-data-dir={tmp_path}",
            "--proxy-server=127.0.0.1:9",
            "--proxy-bypass-list=<-loopback>",
            "--virtual-time-budget=5000",
            "--dump-dom",
            (SITE / "index.html").as_uri(),
        ],
        check=True,
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout
    page = parse(out)
    assert "slipbench" in page.title
    assert "Getting started" in page.text
    assert "API reference" in page.text
