"""The manual's site: it builds in strict mode, and every page of it loads cleanly in a real
headless browser.

- The strict build (mkdocs.yml: `strict`, `validation`) succeeds, and fails on a broken link, a
  page outside the nav and a link to an anchor that is not there, each planted in a copy of the
  docs.
- The site that `scripts/docs` builds (build/site) is served over loopback and every page is
  opened in Debian's chromium (headless_chromium.py): a console error, an uncaught exception, a
  failed request or a response >= 400, or an image that did not load fails the test, naming the
  page and the problem. A planted missing image and a planted script error are shown failing.
- The home page's screenshot is this test's artifact: build/test-artifacts/docs-home.png, kept
  after the run for a person (or a CI job's artifact upload) to look at.

The docs toolchain (mkdocs, Material, mkdocstrings) is installed in the 3.11 .venv only
(requirements-dev.txt), so these tests run there and are skipped under 3.13; under 3.11 a
missing toolchain fails. Without chromium the browser tests fail with the apt hint, unless
HANDSCULPT_SKIP_BROWSER=1.
"""

from __future__ import annotations

import contextlib
import functools
import http.server
import importlib.util
import os
import shutil
import struct
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

if sys.version_info[:2] != (3, 11):
    pytest.skip("the docs toolchain is installed in the 3.11 .venv only (requirements-dev.txt); "
                "the site is built and checked there", allow_module_level=True)

import headless_chromium  # noqa: E402
from headless_chromium import Chromium  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SITE = ROOT / "build" / "site"
SCREENSHOT = ROOT / "build" / "test-artifacts" / "docs-home.png"
# Seconds: a build takes ~1.5 s here, a page ~0.5 s in the browser (~40 pages).
BUILD_TIMEOUT = 120
pytestmark = pytest.mark.timeout(240)


def build(config_dir: Path, site_dir: Path) -> subprocess.CompletedProcess:
    """`mkdocs build --strict` of the mkdocs.yml in `config_dir`, into `site_dir`, as
    scripts/docs runs it."""
    if importlib.util.find_spec("mkdocs") is None:
        pytest.fail("mkdocs is not installed in this Python: run scripts/setup "
                    "(requirements-dev.txt)", pytrace=False)
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site_dir)],
        cwd=config_dir, env=env, capture_output=True, text=True, timeout=BUILD_TIMEOUT,
        check=False)


def docs_copy(into: Path) -> Path:
    """A tree that builds like the repository: mkdocs.yml and docs/ copied (to plant into),
    everything else of the repository linked (mkdocstrings reads python/, snippets may include
    any file)."""
    into.mkdir()
    for entry in ROOT.iterdir():
        if entry.name in ("docs", "mkdocs.yml", "build", ".git"):
            continue
        (into / entry.name).symlink_to(entry)
    shutil.copytree(ROOT / "docs", into / "docs")
    shutil.copy2(ROOT / "mkdocs.yml", into / "mkdocs.yml")
    return into


# --- the strict build ----------------------------------------------------------------------

def test_the_strict_build_succeeds(tmp_path: Path) -> None:
    done = build(ROOT, tmp_path / "site")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "site" / "index.html").is_file()


def _plant_broken_link(docs: Path) -> None:
    with (docs / "platforms.md").open("a", encoding="utf-8") as page:
        page.write("\nSee [the missing page](no-such-page.md).\n")


def _plant_page_outside_nav(docs: Path) -> None:
    (docs / "orphan.md").write_text("# A page no table of contents reaches\n", encoding="utf-8")


def _plant_broken_anchor(docs: Path) -> None:
    with (docs / "platforms.md").open("a", encoding="utf-8") as page:
        page.write("\nSee [a section](install.md#no-such-section).\n")


@pytest.mark.parametrize("plant, message", [
    (_plant_broken_link, "contains a link 'no-such-page.md', but the target is not found"),
    (_plant_page_outside_nav, 'are not included in the "nav" configuration:\n  - orphan.md'),
    (_plant_broken_anchor, "does not contain an anchor '#no-such-section'"),
], ids=["broken-link", "page-outside-nav", "broken-anchor"])
def test_the_strict_build_fails_on(plant, message: str, tmp_path: Path) -> None:
    copy = docs_copy(tmp_path / "repo")
    plant(copy / "docs")
    done = build(copy, tmp_path / "site")
    assert done.returncode != 0
    assert message in done.stderr
    assert "Aborted with 1 warnings in strict mode" in done.stdout + done.stderr


# --- every page in a headless browser ------------------------------------------------------

class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args) -> None:  # noqa: A002 - the base class's name
        pass


@contextlib.contextmanager
def serve(directory: Path) -> Iterator[str]:
    """`directory` over HTTP on loopback in a thread; yields its base URL."""
    handler = functools.partial(_QuietHandler, directory=str(directory))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_port}/"
    finally:
        server.shutdown()
        server.server_close()
        thread.join()


def site_pages(site: Path) -> list[str]:
    """Every page of a built site, as paths relative to it (the 404 page too)."""
    return sorted(p.relative_to(site).as_posix() for p in site.rglob("*.html"))


def page_problems(browser: Chromium, base_url: str, pages: list[str]) -> list[str]:
    """'page: problem' for each problem on each of `pages`."""
    return [f"{page}: {problem}" for page in pages
            for problem in browser.check_page(base_url + page).problems]


@pytest.fixture(scope="module")
def site() -> Path:
    """build/site, built as scripts/docs builds it."""
    done = build(ROOT, SITE)
    assert done.returncode == 0, done.stderr
    return SITE


@pytest.fixture(scope="module")
def browser() -> Iterator[Chromium]:
    if os.environ.get("HANDSCULPT_SKIP_BROWSER") == "1":
        pytest.skip("HANDSCULPT_SKIP_BROWSER=1: the docs' browser check is skipped")
    try:
        headless_chromium.chromium_executable()
    except headless_chromium.ChromiumMissing as exc:
        pytest.fail(f"{exc} (or set HANDSCULPT_SKIP_BROWSER=1 to skip the browser check)",
                    pytrace=False)
    with Chromium() as chromium:
        yield chromium


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", data[16:24])


def test_every_page_loads_with_no_error_and_no_missing_image(site: Path,
                                                               browser: Chromium) -> None:
    """Every page of build/site; the home page's screenshot is kept in build/test-artifacts/
    docs-home.png."""
    pages = site_pages(site)
    assert "index.html" in pages and len(pages) > 10
    with serve(site) as base_url:
        problems = page_problems(browser, base_url, ["index.html"])
        browser.screenshot(SCREENSHOT)
        problems += page_problems(browser, base_url, [p for p in pages if p != "index.html"])
    assert not problems, f"{len(problems)} problems in the built site:\n" + "\n".join(problems)
    assert _png_size(SCREENSHOT) == headless_chromium.VIEWPORT


def _planted_site(site: Path, into: Path, page: str, html: str) -> Path:
    """A copy of the built site with `html` put at the end of `page`'s body."""
    shutil.copytree(site, into)
    target = into / page
    text = target.read_text(encoding="utf-8")
    assert "</body>" in text
    target.write_text(text.replace("</body>", html + "</body>"), encoding="utf-8")
    return into


@pytest.mark.parametrize("html, expected", [
    ('<img src="no-such-picture.png" alt="planted">',
     ["install.html: image did not load: {base}no-such-picture.png",
      "install.html: HTTP 404: {base}no-such-picture.png"]),
    ("<script>plantedUndefinedFunction();</script>",
     ["install.html: uncaught exception: ReferenceError: plantedUndefinedFunction is not "
      "defined"]),
    ("<script>console.error('planted console error');</script>",
     ["install.html: console.error: planted console error"]),
], ids=["missing-image", "script-error", "console-error"])
def test_the_browser_check_fails_on(html: str, expected: list[str], site: Path,
                                    browser: Chromium, tmp_path: Path) -> None:
    planted = _planted_site(site, tmp_path / "site", "install.html", html)
    with serve(planted) as base_url:
        problems = page_problems(browser, base_url, ["install.html", "platforms.html"])
    for line in expected:
        assert any(p.startswith(line.format(base=base_url)) for p in problems), problems
    # Only the planted page is named.
    assert all(p.startswith("install.html: ") for p in problems), problems
