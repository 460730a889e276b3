"""The built documentation site, opened in a real headless browser (issue 26).

``make docs`` builds ``site/`` (``.ci/run`` runs it before the tests); if it is absent the
test builds the site itself into its temporary folder (about a minute), or skips saying
why when MkDocs is not installed. The site is served on 127.0.0.1 and visited page by page
in Debian's ``chromium`` through its ``chromium-driver`` (selenium; no browser is
downloaded). Every page must

- load without an error in the browser console (a failed request counts: a missing
  script, stylesheet or font is one),
- show every image (each ``<img>`` loaded, with a size),
- have its title: a non-empty ``<title>`` and a non-empty first heading,
- and show its formulas as MathML (written at build time: no TeX left unconverted).

Screenshots of the home page and one task page are saved in the test's temporary folder
(``home.png``, ``simulate.png``; the path is printed).
"""

from __future__ import annotations

import functools
import http.server
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SITE = REPO / "site"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
TASK_PAGE = "simulate/"

pytestmark = pytest.mark.slow


def _site_dir(tmp_path_factory) -> Path:
    if (SITE / "index.html").is_file():
        return SITE
    try:
        import mkdocs  # noqa: F401
    except ImportError:
        pytest.skip("site/ is not built (make docs) and MkDocs is not installed to build it: "
                    "pip install -e '.[docs]'")
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1",
           "PYTHONPATH": os.pathsep.join([str(REPO / "src"), os.environ.get("PYTHONPATH", "")])}
    run = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(out)],
                         cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, "the strict build failed:\n" + run.stderr[-3000:]
    return out


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.fixture(scope="module")
def site_url(tmp_path_factory):
    root = _site_dir(tmp_path_factory)
    handler = functools.partial(_Quiet, directory=str(root))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield root, f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


@pytest.fixture(scope="module")
def browser():
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed "
                                    "(pip install -e '.[docs]')")
    if not (CHROMIUM and DRIVER):
        pytest.skip("Debian's chromium and chromium-driver are not installed "
                    "(apt-get install chromium chromium-driver; .ci/run installs them)")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1280,1600", "--no-first-run", "--disable-extensions"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    driver.set_page_load_timeout(60)
    driver.set_script_timeout(60)
    try:
        yield driver
    finally:
        driver.quit()


def _pages(root: Path) -> list[str]:
    """Every page of the site, as a path relative to its root ('' for the home page)."""
    out = []
    for index in sorted(root.rglob("index.html")):
        rel = index.parent.relative_to(root).as_posix()
        out.append("" if rel == "." else rel + "/")
    return out


PAGE_STATE = """
const broken = Array.from(document.images)
  .filter(i => !i.complete || i.naturalWidth === 0).map(i => i.getAttribute('src'));
const h1 = document.querySelector('article h1, .md-content h1');
return {
  title: document.title,
  heading: h1 ? h1.textContent.trim() : '',
  broken: broken,
  images: document.images.length,
  rawTex: document.querySelectorAll('.arithmatex, script[type^="math/tex"]').length,
  math: document.querySelectorAll('math').length,
};
"""


def _visit(driver, url):
    driver.get(url)
    state = driver.execute_script(PAGE_STATE)
    errors = [e["message"] for e in driver.get_log("browser") if e.get("level") == "SEVERE"]
    return state, errors


def test_every_page_opens_cleanly(site_url, browser, tmp_path):
    root, base = site_url
    pages = _pages(root)
    assert len(pages) > 20, f"only {len(pages)} pages in {root}"
    problems = []
    images = 0
    formulas = {}
    for rel in pages:
        state, errors = _visit(browser, base + rel)
        images += state["images"]
        where = "/" + rel
        for e in errors:
            problems.append(f"{where}: console error: {e[:300]}")
        for src in state["broken"]:
            problems.append(f"{where}: image not shown: {src}")
        if not state["title"].strip():
            problems.append(f"{where}: no <title>")
        if not state["heading"]:
            problems.append(f"{where}: no heading (h1)")
        if state["rawTex"]:
            problems.append(f"{where}: {state['rawTex']} formula(s) left as TeX")
        formulas[rel] = state["math"]
        if rel == "":
            browser.save_screenshot(str(tmp_path / "home.png"))
        if rel == TASK_PAGE:
            browser.save_screenshot(str(tmp_path / "simulate.png"))
    print(f"\n{len(pages)} pages, {images} images visited; screenshots in {tmp_path}")
    assert not problems, f"{len(problems)} problems on {len(pages)} pages:\n" + "\n".join(problems[:80])
    # the specification and the notebooks are full of formulas: they are there, as MathML
    assert formulas.get("algorithm/", 0) > 200, formulas.get("algorithm/")
    assert formulas.get("notebooks/02_image_space_model/", 0) > 10
    assert (tmp_path / "home.png").stat().st_size > 10_000
    assert (tmp_path / "simulate.png").stat().st_size > 10_000


def test_the_browser_sees_a_broken_page(site_url, browser, tmp_path):
    """The checks themselves: a page with a missing image and a console error fails them."""
    root, base = site_url
    bad = root / "_broken_test_page.html"
    bad.write_text("<html><head><title></title></head><body><img src='nothere.png'>"
                   "<script>console.error('boom')</script></body></html>")
    try:
        state, errors = _visit(browser, base + bad.name)
    finally:
        bad.unlink()
    assert state["broken"] == ["nothere.png"]
    assert any("boom" in e for e in errors)
    assert not state["title"] and not state["heading"]
