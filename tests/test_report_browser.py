"""The report as a user opens it, in headless Chromium over DevTools: a four-policy synthetic store of the documented
format (tests/synthetic_store.py); the findings-at-a-glance table comes first, its filters hide what they should,
a click on a row unfolds the finding's text, and the page prints to A4 without anything wider than the paper."""

from __future__ import annotations

import base64
import json

import pytest
from browser import CHROMIUM, DevToolsPage
from synthetic_store import several_policies_plan, several_policies_study, write_store
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.report.verdicts import SUPPORTED

_register()
pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="/usr/bin/chromium is missing (apt-get install -y chromium)")
A4_CONTENT_PX = 718
"""CSS pixels across an A4 page inside the report's 10 mm side margins (190 mm at 96 px per inch)."""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("browser")
    run = write_store(root / "run", several_policies_plan(episodes=20))
    (root / "study.json").write_text(json.dumps(several_policies_study()))
    out = root / "report.html"
    result = CliRunner().invoke(app, ["report", str(run), "--study", str(root / "study.json"), "--out", str(out),
                                      "--window", "20"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return out, json.loads(out.with_suffix(".json").read_text())


VISIBLE_ROWS = ("Array.from(document.querySelectorAll('#glance-table tr.finding'))"
                ".filter(r => r.offsetParent !== null).map(r => [r.dataset.verdict, r.dataset.policies, r.id])")


def _choose(page: DevToolsPage, select: str, value: str) -> None:
    page.evaluate(f"(function () {{ var s = document.getElementById({json.dumps(select)}); s.value = "
                  f"{json.dumps(value)}; s.dispatchEvent(new Event('change')); }})()")


def test_the_glance_table_filters_and_opens_a_finding(report, tmp_path):
    path, doc = report
    rows = doc["sections"]["glance"]["rows"]
    findings = {f"{f['id']}|{f['subject']}": f for f in doc["sections"]["findings"]["findings"]}
    with DevToolsPage(tmp_path) as page:
        page.open(path.resolve().as_uri())
        first = page.evaluate("(function () { var t = document.querySelector('main table');"
                              " return [t.id, t.closest('section').id, t.getBoundingClientRect().top]; })()")
        assert first[:2] == ["glance-table", "glance"], "the first table of the page is the glance table"
        assert first[2] < 1000, "and it starts on the first screen"
        assert len(page.evaluate(VISIBLE_ROWS)) == len(rows)

        _choose(page, "glance-verdict", SUPPORTED)
        visible = page.evaluate(VISIBLE_ROWS)
        assert [v for v, _, _ in visible] == [SUPPORTED] * len(visible)
        assert len(visible) == sum(r["verdict"] == SUPPORTED for r in rows) > 0
        assert page.evaluate("document.getElementById('glance-count').textContent").startswith(f"{len(visible)} of")

        _choose(page, "glance-policy", "A2")
        visible = page.evaluate(VISIBLE_ROWS)
        expected = [r for r in rows if r["verdict"] == SUPPORTED and "A2" in r["policies"]]
        assert [a for _, _, a in visible] == [r["anchor"] for r in expected]
        assert all("|A2|" in p for _, p, _ in visible)

        anchor = visible[0][2]
        prose = f"document.querySelector('tr.prose[data-for=\"{anchor}\"]')"
        assert page.evaluate(f"{prose}.offsetParent === null"), "the text starts folded"
        page.click(f"#{anchor}")
        assert page.evaluate(f"{prose}.offsetParent !== null"), "a click unfolds it"
        row = next(r for r in rows if r["anchor"] == anchor)
        text = findings[f"{row['id']}|{row['subject']}"]["text"]
        assert page.evaluate(f"{prose}.textContent") == text
        page.click(f"#{anchor}")
        assert page.evaluate(f"{prose}.offsetParent === null"), "a second click folds it"

        _choose(page, "glance-verdict", "")
        _choose(page, "glance-policy", "")
        assert len(page.evaluate(VISIBLE_ROWS)) == len(rows)
        link = page.evaluate("document.querySelector('#diagnosis a[href^=\"#finding-\"]').getAttribute('href')")
        page.click(f'#diagnosis a[href="{link}"]')
        assert page.wait_for(f"document.querySelector('tr.prose[data-for=\"{link[1:]}\"]').offsetParent !== null"), \
            "a diagnosis link opens its finding"


def test_the_page_prints_to_a4_with_figures_and_the_glance_table(report, tmp_path):
    path, _ = report
    with DevToolsPage(tmp_path, width=A4_CONTENT_PX, height=1000) as page:
        page.open(path.resolve().as_uri())
        page.call("Emulation.setEmulatedMedia", {"media": "print"})
        layout = page.evaluate(
            "({width: document.documentElement.scrollWidth,"
            " glance: document.getElementById('glance-table').getBoundingClientRect().width,"
            " nav: getComputedStyle(document.querySelector('nav')).display,"
            " prose: Array.from(document.querySelectorAll('tr.prose')).every(r => r.offsetParent !== null),"
            " images: Array.from(document.images).map(i => i.getBoundingClientRect().width)})")
        assert layout["width"] <= A4_CONTENT_PX + 1, "nothing is wider than the paper"
        assert 0 < layout["glance"] <= A4_CONTENT_PX and layout["nav"] == "none" and layout["prose"]
        assert layout["images"] and all(0 < w <= A4_CONTENT_PX for w in layout["images"])
        pdf = base64.b64decode(page.call("Page.printToPDF", {"paperWidth": 8.27, "paperHeight": 11.69,
                                                             "preferCSSPageSize": True}, timeout_s=120)["data"])
    assert pdf.startswith(b"%PDF") and len(pdf) > 100_000
