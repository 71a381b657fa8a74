"""plan.html in a real browser: headless Chromium opens the page from disk with the network
blocked, finds every leg and candidate, hovers a rejected candidate and reads its reason, and
sees no console error. A screenshot of each page is kept (in $FIELDPLAN_TEST_ARTIFACTS, or the
test's temporary folder).

Without Chromium or Playwright the tests are skipped with a message; under CI (CI set) they fail
instead, for CI installs both (.ci/run)."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _chromium():
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        exe = None
    if exe is None:
        msg = "plan.html browser tests need Chromium (Debian: apt-get install chromium) and playwright (pip)"
        if os.environ.get("CI"):
            pytest.fail(msg + ": CI must run them")
        pytest.skip(msg)
    return exe


def _plan(tmp_path_factory, name):
    out = tmp_path_factory.mktemp(name)
    proc = subprocess.run([sys.executable, str(ROOT / "cli.py"), "-q", "example", "--field", name, "-o", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module", params=["small", "foulum"])
def planned(request, tmp_path_factory):
    return request.param, _plan(tmp_path_factory, request.param)


@pytest.fixture(scope="module")
def browser():
    exe = _chromium()
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        yield b
        b.close()


def _open(browser, html, artefact):
    """The page opened from disk with every request but the file itself refused; returns the
    page, the console errors and the requests that were tried."""
    ctx = browser.new_context(offline=True, viewport={"width": 1400, "height": 900})
    tried, errors = [], []

    def route(r):
        if r.request.url == html.as_uri():
            r.continue_()
        else:
            tried.append(r.request.url)
            r.abort()
    ctx.route("**/*", route)
    page = ctx.new_page()
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(html.as_uri())
    page.wait_for_selector("body[data-ready='1']", timeout=20000)
    return page, errors, tried


def _artefacts(tmp_path):
    d = Path(os.environ.get("FIELDPLAN_TEST_ARTIFACTS", tmp_path))
    d.mkdir(parents=True, exist_ok=True)
    return d


# A point on a rejected candidate's line where the candidate is the topmost element (legs and
# waypoints are drawn above candidates), in page pixels.
_FREE_POINT = """(id) => {
  const e = document.getElementById(id);
  const n = e.getTotalLength(), m = e.getScreenCTM();
  for (let k = 1; k < 200; k++) {
    const p = e.getPointAtLength(n * ((k * 0.618034) % 1));
    const x = m.a * p.x + m.c * p.y + m.e, y = m.b * p.x + m.d * p.y + m.f;
    if (document.elementFromPoint(x, y) === e) return [x, y];
  }
  return null;
}"""


def test_plan_page_opens_offline_and_shows_every_leg_and_candidate(planned, browser, tmp_path):
    name, out = planned
    html = out / "plan.html"
    report = json.loads((out / "report.json").read_text())
    with open(out / f"{name}.geojson") as fh:        # the field file itself says how many legs
        n_waypoints = sum(f["properties"].get("role") == "waypoint" for f in json.load(fh)["features"])
    page, errors, tried = _open(browser, html, None)
    try:
        assert page.locator("#legs tbody tr").count() == n_waypoints - 1 == len(report["legs"])
        planned_legs = sum(leg["status"] == "planned" for leg in report["legs"])
        assert page.locator("g.legroup").count() == planned_legs
        rejected = [(leg["leg"], j, c) for leg in report["legs"]
                    for j, c in enumerate(leg["candidate_details"]) if c["verdict"] == "rejected"]
        assert page.locator("g.candidate").count() <= len(rejected)
        assert page.locator("g.candidate").count() >= 1
        assert page.locator("g.waypoint").count() == n_waypoints
        # the leg table says what report.json says
        for k, leg in enumerate(report["legs"]):
            cells = page.locator("#legs tbody tr").nth(k).locator("td").all_inner_texts()
            assert cells[0] == str(leg["leg"]) and cells[2] == leg["status"]
            assert cells[5] == (f"{leg['max_kappa']:.2f}" if leg["max_kappa"] is not None else "-")
            accepted = sum(c["verdict"] == "accepted" for c in leg["candidate_details"])
            assert cells[9] == f"{accepted}/{len(leg['candidate_details'])}"
        # hover rejected candidates until one shows: its tooltip names the reason kinds of report.json
        shown = 0
        for k in range(page.locator("g.candidate").count()):
            g = page.locator("g.candidate").nth(k)
            leg, cand = int(g.get_attribute("data-leg")), int(g.get_attribute("data-candidate"))
            at = page.evaluate(_FREE_POINT, f"rejected-{k}")
            if at is None:
                continue
            page.mouse.move(*at)
            tip = page.locator("#tip")
            assert tip.is_visible()
            kinds = tip.locator(".kind").all_inner_texts()
            expected = [r["kind"] for r in report["legs"][leg]["candidate_details"][cand]["reasons"]]
            assert kinds == expected and kinds
            assert f"leg {leg}, rejected candidate {cand}" in tip.inner_text()
            assert page.locator("#worst").get_attribute("visibility") == "visible"
            page.mouse.move(1, 1)
            assert not tip.is_visible()
            shown += 1
            if shown == 3:
                break
        assert shown >= 1
        # a leg chosen in the table is highlighted on the map and plotted
        last = len(report["legs"]) - 1
        page.locator("#legs tbody tr").nth(last).click()
        assert "sel" in page.locator(f"#leg-{last}").get_attribute("class")
        assert page.locator("#kplot path").count() >= 1 and page.locator("#iplot path").count() >= 1
        page.screenshot(path=str(_artefacts(tmp_path) / f"plan-{name}.png"), full_page=True)
        assert errors == []
        assert tried == []
    finally:
        page.context.close()
