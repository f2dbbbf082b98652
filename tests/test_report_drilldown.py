"""The report's drill-down in headless Chromium: click a heatmap cell, its episodes open and a video decodes."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from browser import CHROMIUM, DevToolsPage
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.embodiment import DEFAULT_POSE
from handprior.evaluation import store
from handprior.poses.posefile import Pose, PoseSet, save_pose_set
from handprior.report.html import cell_anchor

_register()
HAVE_CURRENT_DATA = 2


def cli(*args) -> None:
    result = CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)
    assert result.exit_code == 0, result.output


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("drilldown")
    poses = save_pose_set(PoseSet([Pose("default", DEFAULT_POSE, {"method": "default"})]), root / "poses.json")
    run = root / "run"
    cli("eval", "--policy", "scripted", "--policy", "wrong=scripted?hand=left", "--poses", poses,
        "--locations", "left,right", "--episodes", "2", "--workers", "1", "--max-steps", "120", "--image-size", "64",
        "--no-representations", "--record-video", "2", "--out", run)
    out = root / "report.html"
    cli("report", run, "--out", out)
    return out


def test_every_cell_has_a_panel_with_its_episodes_and_videos(report):
    doc = json.loads(report.with_suffix(".json").read_text())
    drill = doc["sections"]["videos"]
    assert drill["available"] and drill["videos"]["embedded"] and drill["videos"]["count"] == 8
    run = report.parent / "run"
    assert drill["videos"]["bytes"] == sum(p.stat().st_size for p in (run / "videos").glob("*.mp4"))
    episodes = {r["episode_id"]: r for r in store.read_episodes(run).to_pylist()}
    cells = {(c["policy"], c["pose"]): c for c in drill["cells"]}
    assert set(cells) == {("scripted", "default"), ("wrong", "default")}
    for cell in cells.values():
        assert len(cell["episodes"]) == 4
        for e in cell["episodes"]:
            assert e["seed"] == episodes[e["episode_id"]]["seed"] and e["stage"] == episodes[e["episode_id"]]["stage"]
            assert e["h"] is not None and e["video"] == f"{e['episode_id']}.mp4"
    page = report.read_text()
    for policy, pose in cells:
        # The success, H_prior, H_target and four behaviour panels each link this cell to its drill-down panel.
        assert page.count(f'href="#{cell_anchor(policy, pose)}"') == 7
        assert f'id="{cell_anchor(policy, pose)}"' in page


@pytest.mark.skipif(not CHROMIUM.exists(), reason="/usr/bin/chromium is missing (apt-get install -y chromium)")
def test_clicking_a_heatmap_cell_opens_it_and_its_video_decodes(report, tmp_path):
    anchor = cell_anchor("wrong", "default")
    panel = f"document.getElementById('{anchor}')"
    with DevToolsPage(tmp_path) as page:
        page.open(report.resolve().as_uri())
        assert page.evaluate(f"getComputedStyle({panel}).display") == "none"
        page.click(f'#success a.cell-link[href="#{anchor}"]')
        deadline = time.monotonic() + 30
        state = None
        while time.monotonic() < deadline:
            state = page.evaluate(f"[getComputedStyle({panel}).display, location.hash, "
                                  f"Array.from({panel}.querySelectorAll('video')).map(v => v.readyState)]")
            if state[2] and min(state[2]) >= HAVE_CURRENT_DATA:
                break
            time.sleep(0.2)
        display, address, ready = state
        assert display == "block" and address == f"#{anchor}"
        assert len(ready) == 4 and min(ready) >= HAVE_CURRENT_DATA, ready
        assert page.evaluate(f"{panel}.querySelectorAll('tbody tr').length") == 4
        assert page.evaluate(f"{panel}.querySelectorAll('svg.activity polyline').length") == 8
        # The other cell stays closed.
        assert page.evaluate(f"getComputedStyle(document.getElementById('{cell_anchor('scripted', 'default')}'))"
                             ".display") == "none"
