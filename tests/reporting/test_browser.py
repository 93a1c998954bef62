"""report.html opened in a real headless browser (Debian's chromium driven by playwright):
every image decodes, nothing fails to load, the console stays free of errors."""

from __future__ import annotations

import base64
import os
import shutil
from pathlib import Path

import pytest

from hftpc_bench.spec.scenario import load_scenario
from hftpc_bench.studies.run import run_scenario

from ..conftest import SCENARIOS

pytestmark = pytest.mark.slow


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        exe = None
    if exe is None:
        if os.environ.get("CI"):  # CI installs both (.ci/run): their absence is a failure
            pytest.fail("chromium or playwright missing; .ci/run installs them")
        pytest.skip("needs Debian's chromium and the playwright package")
    return exe


def open_page(path: Path) -> dict:
    """Load a page; what went wrong: console errors, page errors, failed requests, images
    that did not decode; and the page's counts of images and h1s."""
    from playwright.sync_api import sync_playwright

    problems: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=_chromium(), args=["--no-sandbox"])
        try:
            page = browser.new_page()
            page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}")
                    if m.type == "error" else None)
            page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
            page.on("requestfailed", lambda r: problems.append(f"failed to load: {r.url[:80]}"))
            page.goto(path.resolve().as_uri(), wait_until="load")
            broken = page.eval_on_selector_all(
                "img", "imgs => imgs.filter(i => !(i.complete && i.naturalWidth > 0))"
                       ".map(i => i.alt)")
            problems += [f"image did not load: {alt}" for alt in broken]
            counts = page.evaluate("() => ({img: document.images.length, "
                                   "h1: document.querySelectorAll('h1').length, "
                                   "details: document.querySelectorAll("
                                   "'#manifest details').length})")
        finally:
            browser.close()
    return {"problems": problems, **counts}


@pytest.fixture(scope="module")
def arm_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("browser") / "arm"
    run_scenario(load_scenario(SCENARIOS / "hybrid_arm.yaml"), steps=30, out=out)
    return out


def test_report_loads_cleanly_in_a_browser(arm_dir: Path) -> None:
    seen = open_page(arm_dir / "report.html")
    assert seen["problems"] == []
    assert seen["img"] == len(list((arm_dir / "figures").glob("*.png"))) > 0
    assert seen["h1"] == 1 and seen["details"] == 1


def test_the_browser_check_catches_a_broken_image_and_a_script_error(arm_dir, tmp_path):
    text = (arm_dir / "report.html").read_text(encoding="utf-8")
    bad = "data:image/png;base64," + base64.b64encode(b"not a png").decode()
    text = text.replace("data:image/png;base64,", bad[:-1] + "A", 1)  # first image broken
    text = text.replace("</body>", "<script>undefinedFunction()</script></body>")
    page = tmp_path / "broken.html"
    page.write_text(text, encoding="utf-8")
    problems = open_page(page)["problems"]
    assert any(p.startswith("image did not load") for p in problems)
    assert any("undefinedFunction" in p for p in problems)
