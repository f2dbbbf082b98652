"""The report's paper figures that need the pose tools upstream — Fig. 5a (local PCA view around the augmented
pose), Fig. 5b (the augmentation poses rendered), Table III's paper rows and the Fig. 7-style swap diagram — and a
headless Chromium pass over every section of the report: present, figures decoded, tables filled, videos playable.

The runs are :mod:`test_report`'s (two scripted-expert policies with a swap and its control, a wrist-mask run, a
recorded video); the pose pictures, the augmentation poses and the PCA map come from the real ``handprior poses``
commands, as the demo makes them.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from browser import CHROMIUM, DevToolsPage
from test_poses_build import write_first_frames
from test_report import cli, runs  # noqa: F401  (the module-scoped runs fixture)

from handprior.poses.defaults import shipped_inputs
from handprior.poses.posefile import Pose, PoseSet, save_pose_set
from handprior.report.paper_interventions import extensions, paper_rows

HAVE_CURRENT_DATA = 2


def ok(*args) -> None:
    result = cli(*args)
    assert result.exit_code == 0, result.output


@pytest.fixture(scope="module")
def paper_report(runs, tmp_path_factory):  # noqa: F811
    root = tmp_path_factory.mktemp("paper_figures")
    poses = runs.root / "poses.json"
    training = shipped_inputs().training
    dataset = write_first_frames(root / "P_sim", training.states, training.apple_locations)
    augment = root / "augment.json"
    ok("poses", "augment", "--around", "default", "--pc", "1", "--arms-only", "--poses", poses, "--dataset", dataset,
       "--out", augment)
    ok("poses", "pca", poses, augment, "--arms-only", "--dataset", dataset, "--out", root / "pca.png")
    ok("poses", "render", poses, "--size", "64", "--out", root / "poses.png")
    ok("poses", "render", augment, "--size", "64", "--out", root / "augment.png")
    study = json.loads(runs.study.read_text())
    study.update(pca_png=str(root / "pca.png"), pca_json=str(root / "pca.json"), poses_png=str(root / "poses.png"),
                 augment_png=str(root / "augment.png"), swap_files=[str(runs.root / "swaps.json")])
    study_path = root / "study.json"
    study_path.write_text(json.dumps(study))
    out = root / "report.html"
    ok("report", runs.main, runs.masks, "--study", study_path, "--out", out, "--window", "60")
    return SimpleNamespace(path=out, json=json.loads(out.with_suffix(".json").read_text()),
                           augment=json.loads(augment.read_text()))


def test_fig5a_shows_the_augmented_pose_its_augmentation_poses_and_the_training_starts(paper_report):
    fig5a = paper_report.json["sections"]["augmentation_map"]
    added = {p["name"] for p in paper_report.augment["poses"]}
    assert fig5a["available"] and fig5a["pose"] == "default" and set(fig5a["augmentation_poses"]) == added
    inside = {p["name"] for p in fig5a["points"]}
    assert {"default"} | added <= inside, "the view is centred on the pose and wide enough for its augmentation"
    assert fig5a["starts_in_view"]["P_sim"] > 0, "the training datasets' initial states around the pose are drawn"
    half = fig5a["half_width"]
    assert all(abs(p["pc1"] - fig5a["center"][0]) <= half and abs(p["pc2"] - fig5a["center"][1]) <= half
               for p in fig5a["points"])
    assert paper_report.json["sections"]["augmentation_poses"]["available"]


def test_table3_lists_every_paper_row_and_says_why_one_did_not_run(paper_report):
    rows = paper_report.json["sections"]["paper_interventions"]["rows"]
    assert [(r["base"], r["source"], r["joints"]) for r in rows] == [
        (p.base, p.source, list(p.joints)) for p in paper_rows()]
    assert ["R3"] in [r["joints"] for r in rows], "the single-joint R3 row is shown"
    # These runs swap default ↔ pose02, not the paper's poses: every row is there, not run, with its reason.
    assert all(not r["run"] and "not in the runs" in r["reason"] for r in rows)


def test_table3_names_the_extension_a_swap_file_records(tmp_path):
    requested = Pose("teleop_default+swap[R3,R5]<-right_sim", np.zeros(28), {
        "method": "swap", "base": "teleop_default", "source": "right_sim", "joints": ["R3", "R5"], "control": False,
        "extended": True, "requested": ["R3"]})
    path = save_pose_set(PoseSet([requested]), tmp_path / "paper_r3.json")
    found = extensions(SimpleNamespace(swap_files=(path,)))
    assert found == {("teleop_default", "right_sim", ("R3",)): ("R3", "R5")}


def test_fig7_reads_the_swapped_joints_from_the_runs(runs, paper_report):  # noqa: F811
    drawn = {r["condition"]: r for r in paper_report.json["sections"]["intervention_diagram"]["interventions"]}
    assert set(drawn) == {s.name for s in runs.swaps}
    for swap in runs.swaps:
        assert drawn[swap.name]["joints"] == swap.provenance["joints"]
        assert drawn[swap.name]["base"] == "default" and drawn[swap.name]["source"] == "pose02"
    intervention, control = runs.swaps  # the study names the second as the swap's control
    assert drawn[control.name]["control"] and not drawn[intervention.name]["control"]


@pytest.mark.skipif(not CHROMIUM.exists(), reason="/usr/bin/chromium is missing (apt-get install -y chromium)")
def test_chromium_shows_every_section_with_its_figures_tables_and_videos(paper_report, tmp_path):
    sections = paper_report.json["sections"]
    with DevToolsPage(tmp_path) as page:
        page.open(Path(paper_report.path).resolve().as_uri())
        seen = page.evaluate(
            "Array.from(document.querySelectorAll('section')).map(s => ({id: s.id, available: s.dataset.available,"
            " height: s.getBoundingClientRect().height, missing: s.querySelectorAll('.missing').length,"
            " images: Array.from(s.querySelectorAll('img')).map(i => i.complete && i.naturalWidth > 0),"
            " tables: Array.from(s.querySelectorAll('table')).map(t => t.querySelectorAll('tbody tr').length)}))")
        videos = _load_every_video(page)
    by_id = {s["id"]: s for s in seen}
    assert list(by_id) == list(sections), "every section of report.json is on the page, in order"
    for section_id, shown in by_id.items():
        assert shown["height"] > 0, f"{section_id} is not displayed"
        assert all(shown["images"]), f"{section_id}: a figure did not decode"
        assert all(n > 0 for n in shown["tables"]), f"{section_id}: a table has no rows"
        if sections[section_id]["available"]:
            assert shown["available"] == "yes"
        else:
            assert shown["missing"] > 0, f"{section_id} is unavailable and must say why"
    figures = ("augmentation_map", "augmentation_poses", "intervention_diagram", "poses_figure", "success",
               "hand_prior", "pca", "augmentation", "wrist_masks")
    for section_id in figures + ("paper_interventions", "interventions", "transfer", "videos"):
        assert sections[section_id]["available"], section_id
    assert all(by_id[section_id]["images"] for section_id in figures)
    assert all(by_id[section_id]["tables"] for section_id in ("paper_interventions", "interventions", "transfer"))
    assert sum(len(s["images"]) for s in seen) >= 14
    assert videos and min(videos) >= HAVE_CURRENT_DATA, videos


def _load_every_video(page: DevToolsPage, timeout_s: float = 30) -> list[int]:
    """Ask every ``<video>`` to load (the drill-down panels load theirs lazily) and wait until each has data."""
    page.evaluate("document.querySelectorAll('video').forEach(v => { v.preload = 'auto'; v.load(); })")
    deadline = time.monotonic() + timeout_s
    while True:
        ready = page.evaluate("Array.from(document.querySelectorAll('video')).map(v => v.readyState)")
        if (ready and min(ready) >= HAVE_CURRENT_DATA) or time.monotonic() > deadline:
            return ready
        time.sleep(0.2)
