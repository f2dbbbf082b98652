"""``handprior report`` end to end on real scripted-expert runs: every section, every image, the same numbers as
``handprior metrics --json``, and the page as headless Chromium renders it."""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from browser import CHROMIUM, chromium
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.embodiment import DEFAULT_POSE
from handprior.evaluation import store
from handprior.numerics import parse_numerics
from handprior.poses.diversified import diversified_poses
from handprior.poses.posefile import Pose, PoseSet, save_pose_set
from handprior.report.verdicts import FINDINGS, VERDICTS

TESTS = Path(__file__).parent
FAST = ["--cameras", "cam_high", "--image-size", "32", "--no-representations"]
"""The scripted expert needs no images: one tiny camera, so the runs spend their time on physics."""
SECTION_IDS = ("overview", "findings", "success", "hand_prior", "window_curve", "pose_groups", "behaviour", "interventions",
               "transfer", "wrist_masks", "pca", "diversification", "augmentation", "stages", "videos", "manifests")
IMAGE = re.compile(r'<img [^>]*src="data:image/png;base64,([A-Za-z0-9+/=]+)"')

_register()
runner = CliRunner()


class ImageFeaturePolicy:
    """The scripted expert, exposing representations computed from its images (for the wrist-mask section).

    visual: the mean colour of each quarter of every camera image; token: a fixed random projection of it;
    action: the expert's chunk nudged by the token; action_delta: that chunk minus the joint state.
    """

    CAMERAS = ("cam_high", "cam_left_wrist", "cam_right_wrist")

    def __init__(self, **options):
        from handprior.sim.expert import ScriptedExpert

        self.expert = ScriptedExpert()
        rng = np.random.default_rng(0)
        self.to_token = rng.normal(size=(16, 4 * 3 * len(self.CAMERAS)))
        self.to_action = rng.normal(size=(28, 16))
        self.chunk = None

    def reset(self, seed=None):
        self.expert.reset(seed)

    def act(self, observation):
        self.chunk = self.expert.act(observation)
        return self.chunk

    def representations(self, observation):
        visual = np.concatenate([_quarter_means(observation["pixels"][c]) for c in self.CAMERAS])
        token = np.tanh(self.to_token @ visual)
        action = self.chunk + 0.01 * (self.to_action @ token)
        return {"visual": visual, "token": token, "action": action, "action_delta": action - observation["agent_pos"]}


def _quarter_means(image: np.ndarray) -> np.ndarray:
    h, w = image.shape[0] // 2, image.shape[1] // 2
    return np.concatenate([image[i:i + h, j:j + w].reshape(-1, 3).mean(axis=0) / 255 for i in (0, h) for j in (0, w)])


def cli(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def evaluate(*args) -> None:
    result = cli("eval", "--locations", "left,right", "--episodes", "2", "--workers", "2", *args)
    assert result.exit_code == 0, result.output


@pytest.fixture(scope="module")
def runs(tmp_path_factory, pytestconfig):
    """A run of two policies (auto-hand and left-hand scripted experts) on two poses with a swap and its
    control, and a wrist-mask run of :class:`ImageFeaturePolicy`; plus a PCA map and one recorded video."""
    from handprior.poses.pca import fit_pca
    from handprior.poses.pca_map import pose_map, save_pose_map
    from handprior.interventions.pose_swap import swap_poses

    root = tmp_path_factory.mktemp("report")
    diversified = diversified_poses()
    poses = PoseSet([Pose("default", DEFAULT_POSE, {"method": "default"}),
                     Pose("pose02", diversified["pose02"], {"method": "diversified"})])
    pose_file = save_pose_set(poses, root / "poses.json")
    swaps = swap_poses(poses["default"], poses["pose02"], k=2, control=True)
    swap_file = save_pose_set(PoseSet(swaps), root / "swaps.json")
    main, masks = root / "main", root / "masks"
    evaluate("--policy", "scripted", "--policy", "lefty=scripted?hand=left", "--poses", pose_file,
             "--interventions", swap_file, "--out", main, *FAST)
    mp = pytest.MonkeyPatch()
    mp.syspath_prepend(str(TESTS))  # the spawned workers import this module by name
    try:
        evaluate("--policy", "feat=python:test_report:ImageFeaturePolicy", "--poses", pose_file, "--select", "default",
                 "--mask", "none,left,right,both", "--image-size", "32", "--out", masks)
    finally:
        mp.undo()
    pca_png, pca_json = save_pose_map(
        pose_map(poses, fit_pca(np.array([DEFAULT_POSE, *diversified.values()])), "diversified poses"),
        root / "pca.png", "PCA of the evaluation poses")
    _record_video(main)
    study = {
        "title": "Report test study", "quick": True, "pca_png": pca_png.name, "pca_json": pca_json.name,
        "diversification": {"before": ["lefty"], "after": ["scripted"], "poses": ["default", "pose02"]},
        "augmentation": {"pose": "default", "before": "lefty", "after": "scripted"},
        "swap": {"policy": "lefty", "base": "default", "source": "pose02", "intervention": swaps[0].name,
                 "control": swaps[1].name},
        "notes": ["built by tests/test_report.py"],
    }
    (root / "study.json").write_text(json.dumps(study))
    return SimpleNamespace(root=root, main=main, masks=masks, study=root / "study.json", swaps=swaps)


def _record_video(run: Path) -> None:
    from handprior.data.video import encode_video

    episode = store.read_episodes(run).to_pylist()[0]
    frames = [np.full((32, 32, 3), 40 * i, dtype=np.uint8) for i in range(6)]
    encode_video(run / "videos" / f"{episode['episode_id']}.mp4", frames, fps=20)


@pytest.fixture(scope="module")
def report(runs):
    out = runs.root / "out" / "report.html"
    result = cli("report", runs.main, runs.masks, "--study", runs.study, "--out", out, "--window", "60")
    assert result.exit_code == 0, result.output
    assert str(out) in result.output and str(out.with_suffix(".json")) in result.output
    return SimpleNamespace(html=out.read_text(), json=json.loads(out.with_suffix(".json").read_text()), path=out)


def section(html: str, section_id: str) -> str:
    match = re.search(rf'<section id="{section_id}"[^>]*>(.*?)</section>', html, re.DOTALL)
    assert match, f"section {section_id} is missing"
    return match.group(1)


def test_every_section_is_present_and_every_image_decodes(report):
    from PIL import Image

    for section_id in SECTION_IDS:
        assert report.json["sections"][section_id]["available"], section_id
        section(report.html, section_id)
    images = IMAGE.findall(report.html)
    assert len(images) == report.html.count("<img"), "every image is an embedded PNG"
    assert len(images) >= 9
    for data in images:
        with Image.open(io.BytesIO(base64.b64decode(data))) as image:
            image.load()
            assert image.width >= 300 and image.height >= 200
    assert not re.search(r'(src|href)="(?!data:|#)', report.html), "nothing is fetched: the page works offline"
    assert "<video" in section(report.html, "videos")


def test_report_json_has_the_numbers_of_metrics_json(runs, report):
    metrics = cli("metrics", runs.main, runs.masks, "--json", "--window", "60")
    assert metrics.exit_code == 0
    expected = json.loads(metrics.stdout)
    assert report.json["metrics"]["cells"] == expected["cells"]
    assert report.json["metrics"]["summary"]["groups"] == expected["summary"]["groups"]
    cells = {(c["policy"], c["pose"]): c for c in expected["cells"] if c["condition"] == "none"}
    success = report.json["sections"]["success"]
    assert len(success["cells"]) == len(cells) == 5
    for cell in success["cells"]:
        assert cell["rate"] == cells[(cell["policy"], cell["pose"])]["success_rate"]
        assert cell["ci95"] == cells[(cell["policy"], cell["pose"])]["success_ci95"]
    hand_prior = report.json["sections"]["hand_prior"]
    assert hand_prior["window_steps"] == 60 and hand_prior["window_s"] == 3.0
    assert "T = 60 steps = 3 s at 20 Hz" in section(report.html, "hand_prior")
    curve = report.json["sections"]["window_curve"]
    assert curve["chosen_window"] == 60
    at = {(p["policy"], p["window_steps"]): p for p in curve["points"]}
    assert {w for _, w in at} >= {5, 30, 60, 120} and {p for p, _ in at} >= {"lefty", "scripted"}
    diagnostic = next(g for g in expected["summary"]["groups"]
                      if (g["policy"], g["group"], g["condition"]) == ("scripted", "diagnostic", "none"))
    assert at[("scripted", 60)]["h_prior"] == pytest.approx(diagnostic["h_prior"])


def test_the_window_curve_at_another_t_equals_the_metrics_at_that_t(runs, report):
    """The curve recomputes the metrics at each T from the sources' steps; its labels must be paired with those
    steps in the sources' order (the report's own labels are in canonical order)."""
    metrics = cli("metrics", runs.main, runs.masks, "--json", "--window", "120")
    assert metrics.exit_code == 0
    groups = {(g["policy"], g["group"], g["condition"]): g for g in json.loads(metrics.stdout)["summary"]["groups"]}
    points = [p for p in report.json["sections"]["window_curve"]["points"] if p["window_steps"] == 120]
    assert points
    for point in points:
        assert point["h_prior"] == pytest.approx(groups[(point["policy"], "diagnostic", "none")]["h_prior"])


def test_interventions_use_the_paper_format_and_the_bias_side(runs, report):
    rows = report.json["sections"]["interventions"]["rows"]
    intervention, control = (s.name for s in runs.swaps)
    by_key = {(r["policy"], r["intervention"]): r for r in rows}
    assert set(by_key) == {(p, c) for p in ("lefty", "scripted") for c in ("none", intervention, control)}
    # the left-hand expert has a left-handed residual bias, so its table uses the left-hand rate on right targets
    assert {r["measure"] for r in rows if r["policy"] == "lefty"} == {"left_hand_right_target"}
    # the auto-hand expert takes the apple's side: its H_prior at the base pose is ~0 and its sign (σ pooled over
    # the learned policy's episodes, not its own) picks the measure, as for any policy
    base = next(c for c in report.json["metrics"]["cells"]
                if (c["policy"], c["pose"], c["condition"]) == ("scripted", "default", "none"))
    side = "left_hand_right_target" if base["h_prior"] < 0 else "right_hand_left_target"
    assert {r["measure"] for r in rows if r["policy"] == "scripted"} == {side}
    lefty = by_key[("lefty", "none")]
    assert lefty["k"] == lefty["n"] == 2 and by_key[("lefty", control)]["control"]
    assert by_key[("lefty", intervention)]["test"]["n_pairs"] == 2
    html = section(report.html, "interventions")
    for header in ("Base pose", "Intervention", "Hand rate", "McNemar vs none"):
        assert header in html
    assert "2/2 (100.0%)" in html and "(control)" in html
    transfer = report.json["sections"]["transfer"]["rows"]
    assert {(r["intervention"], r["policy"]) for r in transfer} == {(c, p) for p in ("lefty", "scripted")
                                                                    for c in (intervention, control)}
    assert all(r["source"] == "pose02" and r["base"] == "default" for r in transfer)


def test_wrist_masks_have_success_tests_and_distance_curves(report):
    data = report.json["sections"]["wrist_masks"]
    conditions = {c["condition"]: c for c in data["conditions"]}
    assert list(conditions) == ["none", "wrist_mask_left", "wrist_mask_right", "wrist_mask_both"]
    assert all(c["success"]["n"] == 4 for c in conditions.values())
    assert conditions["none"]["success_test"] is None and conditions["wrist_mask_both"]["success_test"]["n_pairs"] == 4
    curves = data["curves"]
    assert {(c["mask"], c["apple_location"], c["name"]) for c in curves} == {
        (m, loc, n) for m in ("left", "right", "both") for loc in ("left", "right")
        for n in ("visual", "token", "action", "action_delta")}
    for curve in curves:
        assert curve["t_s"] == [t / 20 for t in curve["t_steps"]]
        assert curve["n"][0] == 2 and max(curve["n"]) == 2, "two episodes per apple side; some end sooner"
    visual_both = next(c for c in curves if (c["mask"], c["name"]) == ("both", "visual"))
    assert min(visual_both["mean_distance"]) > 0, "zero-filled wrist images move the visual features"


def test_study_sections_and_findings(report):
    sections = report.json["sections"]
    diversification = sections["diversification"]["comparisons"][0]
    assert (diversification["before"], diversification["after"]) == ("lefty", "scripted")
    assert [p["pose"] for p in diversification["poses"]] == ["default", "pose02"]
    assert diversification["test"]["n_pairs"] == 8
    assert sections["augmentation"]["at_pose"]["poses"][0]["pose"] == "default"
    assert {p["name"] for p in sections["pca"]["map"]["points"]} >= {"default", "pose02"}
    findings = sections["findings"]["findings"]
    ids = {f["id"] for f in findings}
    assert {"sample_size", "residual_bias", "diversification", "augmentation", "swap_intervention", "swap_contrast",
            "wrist_mask_both_success", "wrist_mask_same_side"} <= ids
    assert all(f["verdict"] in VERDICTS and f["id"] in FINDINGS for f in findings)
    sample = next(f for f in findings if f["id"] == "sample_size")
    assert sample["verdict"] == "measured" and "quick" in sample["text"]
    swap = next(f for f in findings if f["id"] == "swap_intervention")
    assert swap["n"] > 0 and swap["ci95"] is not None
    # Not testable where the bias the swap is to remove is not there: then it is out of the family (no adjusted p).
    assert (swap["verdict"] == "not_testable") == (swap["p_adjusted"] is None)
    assert swap["p_adjusted"] is None or swap["p_adjusted"] >= swap["p_value"]
    assert "How to read the verdicts" in report.html
    assert sections["stages"]["stages"]["scripted"]
    manifests = sections["manifests"]["runs"]
    assert len(manifests) == 2 and all(m["manifest"]["pose_set_hash"] for m in manifests)
    assert "pose_set_hash" in section(report.html, "manifests")
    for run in manifests:  # scripted experts run no model: no precision, but the eval process's CPU and BLAS
        numerics = parse_numerics(run["manifest"]["numerics"])
        assert numerics.precision is None and numerics.cpu_model and numerics.numpy_blas
    assert parse_numerics(sections["manifests"]["numerics"]).cpu_model == numerics.cpu_model
    assert sections["manifests"]["trainings"] == {}
    assert f"no model precision · {numerics.cpu_model}" in section(report.html, "manifests")


def test_sections_without_their_inputs_say_so(runs, tmp_path):
    out = tmp_path / "bare.html"
    result = cli("report", runs.masks, "--out", out)
    assert result.exit_code == 0, result.output
    doc = json.loads(out.with_suffix(".json").read_text())
    for section_id in ("datasets", "training", "interventions", "transfer", "pca", "diversification", "augmentation",
                       "videos"):
        assert not doc["sections"][section_id]["available"], section_id
        assert doc["sections"][section_id]["note"]
    assert "No episode videos were recorded" in section(out.read_text(), "videos")
    assert doc["sections"]["wrist_masks"]["available"]


@pytest.mark.parametrize(
    ("study", "message"),
    [({"diversification": {"before": ["nobody"], "after": ["scripted"]}}, "diversification.before[0]"),
     ({"augmentation": {"pose": "default", "before": "lefty"}}, "'after' is required"),
     ({"swap": {"intervention": "nothing"}}, "swap.intervention"),
     ({"pca_png": "missing.png"}, "pca_png"),
     ({"colour": "red"}, "unknown key(s) colour")],
)
def test_a_bad_study_exits_1_naming_the_field(runs, tmp_path, monkeypatch, study, message):
    from handprior.cli import _common

    monkeypatch.setattr(_common.err, "width", 10_000)
    path = tmp_path / "study.json"
    path.write_text(json.dumps(study))
    result = cli("report", runs.main, "--study", path, "--out", tmp_path / "r.html")
    assert result.exit_code == 1
    assert message in result.output and str(path) in result.output
    assert not (tmp_path / "r.html").exists()


def test_the_same_run_given_twice_is_refused(runs, tmp_path, monkeypatch):
    from handprior.cli import _common

    monkeypatch.setattr(_common.err, "width", 10_000)
    result = cli("report", runs.main, runs.main, "--out", tmp_path / "r.html")
    assert result.exit_code == 1 and "is a run given twice" in result.output


@pytest.mark.skipif(not CHROMIUM.exists(), reason="/usr/bin/chromium is missing (apt-get install -y chromium)")
def test_headless_chromium_decodes_every_image_and_shows_every_section(report, tmp_path):
    url = report.path.resolve().as_uri()
    dom = chromium(tmp_path, "--virtual-time-budget=10000", "--dump-dom", url)
    assert dom.returncode == 0, dom.stderr
    n_images = report.html.count("<img")
    assert f'data-images-checked="{n_images}"' in dom.stdout, "the page's image check ran"
    assert dom.stdout.count('data-decoded="yes"') == n_images and 'data-decoded="no"' not in dom.stdout
    for section_id in SECTION_IDS:
        assert f'<section id="{section_id}"' in dom.stdout
    screenshot = tmp_path / "report.png"
    shot = chromium(tmp_path, f"--screenshot={screenshot}", "--window-size=1400,6000", "--hide-scrollbars", url)
    assert shot.returncode == 0 and screenshot.stat().st_size > 50_000, shot.stderr
    if os.environ.get("HANDPRIOR_SAVE_SCREENSHOT"):
        shutil.copy(screenshot, TESTS.parent / "docs" / "report_screenshot.png")
