"""The built book, opened in a real headless browser (Debian's Chromium via Selenium).

For every page in the table of contents: the chapter's title is there, every image
loaded, MathJax typeset the math (no raw ``$$`` left), no cell shows a traceback or an
error, the browser's console logs no error, nothing is fetched from another site (a CDN),
no Markdown pipe table is left as raw text, and launch links open ``.ipynb`` notebooks.
On the pages converted to numbered figures (:data:`CONVERTED_PAGES`), every image sits in
a captioned figure and no visible code cell is longer than 15 lines. ``make test`` builds
the book first and sets INDOORLOC_REQUIRE_BOOK=1, so a missing build fails there instead
of skipping.
"""

from __future__ import annotations

import functools
import http.server
import os
import re
import shutil
import tempfile
import threading
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
HTML = ROOT / "_build" / "html"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")

pytestmark = pytest.mark.book

CONVERTED_PAGES = (
    "notebooks/introduction",
    "notebooks/odometry",
    "notebooks/sensors",
    "notebooks/simulated_lab",
    "notebooks/speed_estimation",
    "notebooks/calibration",
    "notebooks/filtering",
    "notebooks/gyrodometry",
    "notebooks/northstar_fusion",
    "notebooks/consistent_filter",
    "notebooks/whole_log",
    "notebooks/navigation",
    "notebooks/experiments",
    "notebooks/reproduction",
    "notebooks/real_robots",
)
"""Pages whose figures are all numbered and captioned and whose visible code is short:
every chapter."""

MAX_VISIBLE_CELL_LINES = 15


def toc_files() -> list[str]:
    toc = yaml.safe_load((ROOT / "book" / "_toc.yml").read_text())
    files = [toc["root"]]
    for part in toc.get("parts", []):
        files += [c["file"] for c in part["chapters"]]
    return files


def source_title(file: str) -> str:
    text = (ROOT / f"{file}.md").read_text()
    return re.search(r"^# (.+)$", text, re.MULTILINE).group(1).strip()


def _require(condition: bool, why: str) -> None:
    if not condition:
        if os.environ.get("INDOORLOC_REQUIRE_BOOK") == "1":
            pytest.fail(why)
        pytest.skip(why)


@pytest.fixture(scope="module")
def site():
    _require((HTML / "index.html").exists(), "book not built (run `make book`)")

    class Handler(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):  # keep the test output clean
            pass

    handler = functools.partial(Handler, directory=str(HTML))

    class Quiet(http.server.ThreadingHTTPServer):
        def handle_error(self, request, client_address):  # browsers drop connections
            pass

    server = Quiet(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


@pytest.fixture(scope="module")
def browser():
    _require(bool(CHROMIUM and CHROMEDRIVER), "chromium/chromedriver not installed")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    profile = tempfile.mkdtemp(prefix="indoorloc-chromium-")
    # The machine's network is closed: no background connections, no first-run fetches.
    for flag in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        f"--user-data-dir={profile}",
    ):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    driver.set_page_load_timeout(60)
    driver.set_script_timeout(60)
    yield driver
    driver.quit()
    shutil.rmtree(profile, ignore_errors=True)


def _open(browser, site: str, path: str) -> None:
    """Load ``path`` and make sure all of it arrived: under load a page was seen cut
    short (its header there, its article and footer not), and the checks then read
    the wrong document. A page whose file ends in the theme's footer is reloaded until
    the footer is there, three tries at most."""
    whole = 'class="bd-footer"' in (HTML / path).read_text(encoding="utf-8")
    arrived = "return !!document.querySelector('footer.bd-footer')"
    for _ in range(3):
        browser.get(f"{site}/{path}")
        if not whole or browser.execute_script(arrived):
            return
    pytest.fail(f"{path}: the page did not arrive whole in three tries")


WAIT_FOR_MATHJAX = """
const done = arguments[arguments.length - 1];
if (!window.MathJax || !MathJax.startup) { done("no-mathjax"); return; }
MathJax.startup.promise.then(() => done("ok")).catch(e => done("error: " + e));
"""

IMAGES = """
return Array.from(document.images)
    .map(i => [i.getAttribute('src'), i.complete && i.naturalWidth > 0]);
"""

# Everything the page loaded itself (scripts, styles, images, fonts, frames), by URL.
RESOURCES = """
return performance.getEntriesByType('resource').map(e => e.name)
    .concat(Array.from(document.querySelectorAll('script[src], img[src], iframe[src]'))
        .map(e => e.src))
    .concat(Array.from(document.querySelectorAll('link[rel=stylesheet][href]'))
        .map(e => e.href));
"""

# Images in the chapter's text that are not inside a figure with a caption.
UNCAPTIONED_IMAGES = """
const article = document.querySelector('article') || document.body;
return Array.from(article.querySelectorAll('img'))
    .filter(i => { const f = i.closest('figure'); return !(f && f.querySelector('figcaption')); })
    .map(i => i.getAttribute('src'));
"""

# Caption numbers of figures that hold a table and no image (they should read "Table").
TABLE_CAPTION_NUMBERS = """
const article = document.querySelector('article') || document.body;
return Array.from(article.querySelectorAll('figure'))
    .filter(f => f.querySelector('table') && !f.querySelector('img'))
    .map(f => f.querySelector('.caption-number'))
    .filter(n => n !== null)
    .map(n => n.textContent.trim());
"""

# Lines of each code cell whose input the reader sees (not removed, not folded away).
VISIBLE_INPUT_LINES = """
return Array.from(document.querySelectorAll('.cell'))
    .filter(c => !c.classList.contains('tag_hide-input') && !c.classList.contains('tag_hide-cell'))
    .map(c => c.querySelector('.cell_input pre'))
    .filter(pre => pre !== null)
    .map(pre => pre.textContent.replace(/\\n$/, '').split('\\n').length);
"""

PIPE_TABLE = re.compile(r"\|\s*:?-{3,}:?\s*\|")


@pytest.mark.parametrize("file", toc_files())
def test_page(site, browser, file):
    browser.get_log("browser")  # drop what the last page logged
    _open(browser, site, f"{file}.html")
    math_nodes = browser.execute_script("return document.querySelectorAll('.math').length")
    status = browser.execute_async_script(WAIT_FOR_MATHJAX)
    if math_nodes:
        assert status == "ok", f"MathJax did not load: {status}"
        typeset = browser.execute_script("return document.querySelectorAll('mjx-container').length")
        assert typeset >= math_nodes * 0.9, f"{typeset} of {math_nodes} math nodes typeset"
    merrors = browser.execute_script("return document.querySelectorAll('mjx-merror').length")
    assert merrors == 0, f"{merrors} formulas MathJax could not typeset"
    raw = browser.execute_script(
        "return Array.from(document.querySelectorAll('mjx-container'))"
        ".map(e => e.textContent).filter(t => t.includes('\\\\'))"
    )
    assert not raw, f"formulas with a raw backslash in their output: {raw[:3]}"
    article = browser.execute_script(
        "return (document.querySelector('article') || document.body).innerText"
    )
    assert "$$" not in article, "raw $$ left in the page"
    assert "\\begin{" not in article, "raw LaTeX left in the page"
    h1 = browser.execute_script(
        "const h = document.querySelector('article h1'); return h ? h.innerText : ''"
    )
    # Sphinx typesets quotes ("Instructor's" -> "Instructor’s") and numbers chapters.
    assert source_title(file) in h1.replace("#", "").replace("\u2019", "'").strip()
    images = browser.execute_script(IMAGES)
    broken = [src for src, ok in images if not ok]
    assert not broken, f"images that did not load: {broken}"
    figures = (ROOT / f"{file}.md").read_text().count("plt.show()")
    assert len(images) >= figures, f"{figures} figures in the source, {len(images)} images shown"
    outputs = browser.execute_script(
        "return Array.from(document.querySelectorAll('.cell_output, .output'))"
        ".map(e => e.innerText)"
    )
    for text in outputs:
        assert "Traceback (most recent call last)" not in text
        assert not re.search(r"^\w*(Error|Exception):", text, re.MULTILINE), text[:500]
    errors = browser.execute_script(
        "return document.querySelectorAll("
        "'.output.traceback, .output.error, .output.stderr').length"
    )
    assert errors == 0, "a cell shows an error or stderr output"


def test_every_chapter_is_in_the_toc():
    listed = set(toc_files())
    on_disk = {f"notebooks/{p.stem}" for p in (ROOT / "notebooks").glob("*.md")}
    assert on_disk <= listed, f"chapters missing from book/_toc.yml: {sorted(on_disk - listed)}"


def _console_errors(browser) -> list[str]:
    # Chromium asks every site for /favicon.ico; the book has none, which is no error.
    return [
        e["message"]
        for e in browser.get_log("browser")
        if e["level"] == "SEVERE" and "favicon.ico" not in e["message"]
    ]


@pytest.mark.parametrize("file", toc_files())
def test_page_is_clean(site, browser, file):
    """No console error, nothing from another site, no raw pipe table, .ipynb launch links."""
    browser.get_log("browser")
    _open(browser, site, f"{file}.html")
    browser.execute_async_script(WAIT_FOR_MATHJAX)
    errors = _console_errors(browser)
    assert not errors, f"console errors: {errors[:3]}"
    served = (site, "data:", "blob:")  # inline data (an animation's frames) is no other site
    foreign = sorted({u for u in browser.execute_script(RESOURCES) if not u.startswith(served)})
    assert not foreign, f"assets from another site: {foreign[:5]}"
    paragraphs = browser.execute_script(
        "const a = document.querySelector('article') || document.body;"
        "return Array.from(a.querySelectorAll('p')).map(p => p.innerText)"
    )
    raw = [p for p in paragraphs if PIPE_TABLE.search(p)]
    assert not raw, f"a Markdown table left as text: {raw[0][:200]}"
    launch = browser.execute_script(
        "return Array.from(document.querySelectorAll('a[href]')).map(a => a.href)"
        ".filter(h => h.includes('colab.research.google.com') || h.includes('mybinder.org'))"
    )
    wrong = [h for h in launch if not re.search(r"\.ipynb($|[?#])", h)]
    assert not wrong, f"launch links that do not open a notebook: {wrong}"
    # Colab would open the .ipynb from the repository, which holds only the MyST sources
    assert not [h for h in launch if "colab.research.google.com" in h]
    if file.startswith("notebooks/"):
        assert any("mybinder.org" in h for h in launch), "a chapter without its Binder button"


@pytest.mark.parametrize("file", CONVERTED_PAGES)
def test_figures_are_captioned_and_code_is_short(site, browser, file):
    _open(browser, site, f"{file}.html")
    loose = browser.execute_script(UNCAPTIONED_IMAGES)
    assert not loose, f"images outside a captioned figure: {loose}"
    numbers = browser.execute_script(TABLE_CAPTION_NUMBERS)
    misnamed = [n for n in numbers if not n.startswith("Table")]
    assert not misnamed, f"tables numbered as figures: {misnamed}"
    lengths = browser.execute_script(VISIBLE_INPUT_LINES)
    long = [n for n in lengths if n > MAX_VISIBLE_CELL_LINES]
    assert not long, f"visible code cells of {long} lines (at most {MAX_VISIBLE_CELL_LINES})"


def test_converted_pages_are_in_the_toc():
    assert set(CONVERTED_PAGES) <= set(toc_files())


def test_a_nameless_script_is_listed_once():
    # Sphinx 7 lists sphinx-thebe's inline configuration under None and under "".
    import sys

    from sphinx.builders.html._assets import _JavaScript

    sys.path.insert(0, str(ROOT / "book" / "_ext"))
    try:
        from indoorloc_book import unique_scripts
    finally:
        sys.path.remove(str(ROOT / "book" / "_ext"))
    body = "const THEBE_JS_URL = 'x'"
    scripts = [
        _JavaScript("_static/doctools.js", priority=200),
        _JavaScript(None, body=body),
        _JavaScript("", body=body),
        _JavaScript("", body="const other = 1"),
    ]
    kept = unique_scripts(scripts)
    assert [js.attributes.get("body") for js in kept] == [None, body, "const other = 1"]


def test_the_index_lists_the_glossary_and_the_chapters_topics(site, browser):
    _open(browser, site, "genindex.html")
    entries = browser.execute_script(
        "return Array.from(document.querySelectorAll('article table.indextable a'))"
        ".map(a => [a.innerText.trim(), a.getAttribute('href')])"
    )
    names = {name for name, _ in entries}
    glossary = (ROOT / "book" / "glossary.md").read_text().split("```{glossary}")[1]
    terms = {t for t in glossary.split("```")[0].splitlines() if t and not t[0].isspace()}
    assert len(terms) > 30 and not terms - names, sorted(terms - names)
    # the chapters' own entries lead into the chapters, not only to the glossary
    chapters = {href.split("#")[0] for _, href in entries if href.startswith("notebooks/")}
    assert len(chapters) >= 12, sorted(chapters)
    _open(browser, site, "notebooks/odometry.html")  # a chapter's sidebar leads to the index
    toc_links = browser.execute_script(
        "return Array.from(document.querySelectorAll('nav a')).map(a => a.getAttribute('href'))"
    )
    assert any(h and h.endswith("genindex.html") for h in toc_links)
