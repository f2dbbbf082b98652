"""``handprior dataset convert`` and ``handprior dataset check`` on small written datasets (no simulator).

Every rule of the check has a test below that breaks a fresh dataset in exactly that way and expects exactly that
problem, naming the loader the rule serves. The rules follow Isaac-GR00T N1.5's ``gr00t/data/dataset.py``
(``LeRobotSingleDataset._get_metadata``, ``_get_trajectories``, ``_get_tasks``) and lerobot 0.3 / 0.4.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Callable

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.data.mixture import DatasetEntry, export_groot_mixture
from handprior.data.stats import QUANTILE_KEYS
from handprior.data.writer import DatasetWriter

CAMERAS = ("cam_high", "cam_left_wrist", "cam_right_wrist")
GROOT = "Isaac-GR00T N1.5 LeRobotSingleDataset"
GROOT_G1 = "Isaac-GR00T N1.5 unitree_g1 data config"
V3_VIDEO = "videos/observation.images.cam_left_wrist/chunk-000/file-000.mp4"


def _episode(n: int, k: int):
    rng = np.random.default_rng(k)
    states = rng.normal(size=(n, 28)).astype(np.float32)
    images = {c: rng.integers(0, 256, size=(n, 32, 32, 3), dtype=np.uint8) for c in CAMERAS}
    metadata = {"policy": "expert", "pose": f"pose{k:02d}", "pose_values": [0.0] * 28, "apple_location": "left",
                "success": True, "hand": "left", "seed": k}
    return states, states + 0.01, images, metadata


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ds") / "P"
    with DatasetWriter(root, fps=20.0, cameras="high,wrist", image_size=(32, 32)) as writer:
        for k, n in enumerate((7, 9)):
            writer.add_episode(*_episode(n, k))
    return root


@pytest.fixture(scope="module")
def dataset_v30(dataset, tmp_path_factory) -> Path:
    dst = tmp_path_factory.mktemp("v30") / "P"
    result = run("dataset", "convert", "--to", "v3.0", dataset, dst)
    assert result.exit_code == 0, result.output
    return dst


def run(*args):
    _register()
    return CliRunner().invoke(app, [str(a) for a in args])


def problems_of(root: Path) -> list[dict]:
    result = run("dataset", "check", root, "--json")
    report = json.loads(result.stdout)
    assert result.exit_code == (1 if report["problems"] else 0)
    return report["problems"]


def edit_json(path: Path, change: Callable[[dict], None]) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def test_a_fresh_dataset_passes_and_says_for_which_loaders(dataset):
    result = run("dataset", "check", dataset, "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout) == {"dataset": str(dataset), "ok": True, "problems": [],
                                         "loaders": f"lerobot 0.3 and {GROOT} (unitree_g1 config)"}
    result = run("dataset", "check", dataset)
    assert result.exit_code == 0 and "lerobot 0.3 and Isaac-GR00T N1.5" in result.output


STATS, MODALITY, INFO = "meta/stats.json", "meta/modality.json", "meta/info.json"


def _without(mapping: dict, key: str) -> None:
    del mapping[key]


V21_BREAKS: dict[str, tuple[Callable[[Path], None], str, str]] = {
    # GR00T N1.5 slices every stat of state and action by the modality slices (point 1 of issue #31)
    "count not per dimension": (
        lambda r: edit_json(r / STATS, lambda s: s["action"].update(count=[16])),
        "action count has shape (1,), not (28,)", GROOT),
    "a quantile not per dimension": (
        lambda r: edit_json(r / STATS, lambda s: s["observation.state"].update(q99=s["observation.state"]["q99"][:7])),
        "observation.state q99 has shape (7,), not (28,)", GROOT),
    # GR00T validates every stats.json entry, cameras too, and rewrites the file if one fails (point 2)
    "camera stats lack q01": (
        lambda r: edit_json(r / STATS, lambda s: _without(s["observation.images.cam_left_wrist"], "q01")),
        "observation.images.cam_left_wrist lacks q01", GROOT),
    "timestamp stats lack q99": (
        lambda r: edit_json(r / STATS, lambda s: _without(s["timestamp"], "q99")), "timestamp lacks q99", GROOT),
    "stats.json missing": (lambda r: (r / STATS).unlink(), "missing: GR00T recomputes the stats", GROOT),
    # GR00T json.loads every line of episodes.jsonl and tasks.jsonl, lerobot 0.3's jsonlines refuses blank ones (point 4)
    "blank line in tasks.jsonl": (
        lambda r: (r / "meta/tasks.jsonl").write_text((r / "meta/tasks.jsonl").read_text() + "\n"),
        "tasks.jsonl: line 2 is blank", f"lerobot 0.3, {GROOT}"),
    "blank line in episodes.jsonl": (
        lambda r: (r / "meta/episodes.jsonl").write_text((r / "meta/episodes.jsonl").read_text().replace("\n", "\n\n", 1)),
        "episodes.jsonl: line 2 is blank", f"lerobot 0.3, {GROOT}"),
    "blank line in episodes_stats.jsonl": (
        lambda r: (r / "meta/episodes_stats.jsonl").write_text("\n" + (r / "meta/episodes_stats.jsonl").read_text()),
        "episodes_stats.jsonl: line 1 is blank", "lerobot 0.3"),
    "torn last line of tasks.jsonl": (
        lambda r: (r / "meta/tasks.jsonl").write_text((r / "meta/tasks.jsonl").read_text() + '{"task_'),
        "tasks.jsonl: line 2 is not JSON", f"lerobot 0.3, {GROOT}"),
    # GR00T's own unitree_g1 config loads video.rs_view, state/action.left_arm …, annotation.human.task_description
    "no rs_view alias": (
        lambda r: edit_json(r / MODALITY, lambda m: _without(m["video"], "rs_view")), "lacks video.rs_view", GROOT_G1),
    "no state.left_arm": (
        lambda r: edit_json(r / MODALITY, lambda m: m["state"].update(left=m["state"].pop("left_arm"))),
        "lacks state.left_arm", GROOT_G1),
    "no task annotation": (
        lambda r: edit_json(r / MODALITY, lambda m: m.update(annotation={})),
        "lacks annotation.human.task_description", GROOT_G1),
    # GR00T reads a video's height/width by names, its fps and channels from info (point 6)
    "video fps missing": (
        lambda r: edit_json(r / INFO, lambda i: _without(i["features"]["observation.images.cam_high"]["info"],
                                                         "video.fps")),
        "info.video.fps is None, not a positive number", GROOT),
    "video channels zero": (
        lambda r: edit_json(r / INFO, lambda i: i["features"]["observation.images.cam_high"]["info"].update(
            {"video.channels": 0})),
        "info.video.channels is 0, not a positive number", GROOT),
    "video names lack width": (
        lambda r: edit_json(r / INFO, lambda i: i["features"]["observation.images.cam_high"].update(
            names=["height", "w", "channel"])),
        "lack 'width'", GROOT),
    "modality slice outside the vector": (
        lambda r: edit_json(r / MODALITY, lambda m: m["state"]["left_arm"].update(end=40)),
        "state.left_arm", GROOT),
    "modality video names a non-video": (
        lambda r: edit_json(r / MODALITY, lambda m: m["video"]["cam_left_wrist"].update(original_key="action")),
        "video.cam_left_wrist names 'action', not a video", GROOT),
    "episodes_stats.jsonl missing": (lambda r: (r / "meta/episodes_stats.jsonl").unlink(), "missing", "lerobot 0.3"),
    "info lacks chunks_size": (
        lambda r: edit_json(r / INFO, lambda i: _without(i, "chunks_size")), "lacks 'chunks_size'", "lerobot 0.3"),
    "totals off": (
        lambda r: edit_json(r / INFO, lambda i: i.update(total_frames=i["total_frames"] + 1)),
        "do not match the episodes", "lerobot 0.3"),
    "video deleted": (
        lambda r: (r / "videos/chunk-000/observation.images.cam_high/episode_000001.mp4").unlink(),
        "episode_000001.mp4: video of episode 1, camera observation.images.cam_high, is missing", GROOT),
    "video truncated": (
        lambda r: truncate(r / "videos/chunk-000/observation.images.cam_right_wrist/episode_000000.mp4"),
        "episode_000000.mp4", GROOT),
}


@pytest.mark.parametrize("case", list(V21_BREAKS))
def test_each_v21_rule_fails_on_a_dataset_broken_in_exactly_its_way(case, dataset, tmp_path):
    damage, message, loader = V21_BREAKS[case]
    broken = tmp_path / "broken"
    shutil.copytree(dataset, broken)
    damage(broken)
    first, *others = problems_of(broken)
    assert message in f"{first['path']}: {first['message']}" and loader in first["needed_by"], first
    assert all(p["path"] == str(broken) for p in others), others  # at most the reader's refusal as well


def test_video_names_other_than_the_lerobot_triple_pass(dataset, tmp_path):
    """GR00T N1.5 reads height and width by name and the fps and channels from ``info``: ``channels`` is fine."""
    copy = tmp_path / "copy"
    shutil.copytree(dataset, copy)
    edit_json(copy / INFO, lambda i: i["features"]["observation.images.cam_high"].update(
        names=["height", "width", "channels"]))
    assert problems_of(copy) == []


def test_a_v30_copy_is_checked_for_lerobot_04_only(dataset_v30, tmp_path):
    result = run("dataset", "check", dataset_v30)
    assert result.exit_code == 0, result.output
    assert "lerobot 0.4 can load it as it is" in result.output and "GR00T N1.5 reads no v3.0" in result.output
    copy = tmp_path / "copy"
    shutil.copytree(dataset_v30, copy)
    (copy / MODALITY).unlink()  # GR00T's files: not a v3.0 rule
    edit_json(copy / STATS, lambda s: s["action"].update(count=[16]))  # lerobot 0.4 keeps count [n]
    assert problems_of(copy) == []


V30_BREAKS: dict[str, tuple[Callable[[Path], None], str]] = {
    # issue #32 point 6: a v3.0 copy with a video deleted or truncated passed
    "video deleted": (lambda r: (r / V3_VIDEO).unlink(), "file-000.mp4: video of episode 0"),
    "video truncated": (lambda r: truncate(r / V3_VIDEO), "file-000.mp4"),
    "stats.json missing": (lambda r: (r / STATS).unlink(), "stats.json: missing"),
    "episodes lack the quantile columns": (
        lambda r: pq.write_table(pq.read_table(r / "meta/episodes/chunk-000/file-000.parquet").drop_columns(
            ["stats/action/q10"]), r / "meta/episodes/chunk-000/file-000.parquet"),
        "no stats/action/{q10} columns (lerobot 0.4 cannot append to it)"),
    "tasks.parquet missing": (lambda r: (r / "meta/tasks.parquet").unlink(), "tasks.parquet"),
}


@pytest.mark.parametrize("case", list(V30_BREAKS))
def test_each_v30_rule_fails_on_a_copy_broken_in_exactly_its_way(case, dataset_v30, tmp_path):
    damage, message = V30_BREAKS[case]
    broken = tmp_path / "broken"
    shutil.copytree(dataset_v30, broken)
    damage(broken)
    problems = problems_of(broken)
    assert problems and message in f"{problems[0]['path']}: {problems[0]['message']}", problems
    assert all(p["needed_by"] == "lerobot 0.4" for p in problems)


def test_convert_to_v30_writes_the_per_episode_quantile_columns(dataset, dataset_v30, tmp_path):
    columns = set(pq.read_schema(dataset_v30 / "meta/episodes/chunk-000/file-000.parquet").names)
    for feature in ("observation.state", "action", "observation.images.cam_high", "timestamp", "index"):
        assert {f"stats/{feature}/{q}" for q in QUANTILE_KEYS} <= columns, feature
    assert json.loads((dataset_v30 / STATS).read_text())["action"]["count"] == [16]  # lerobot's shape
    assert run("dataset", "convert", "--to", "v3.0", dataset, dataset_v30).exit_code == 1  # not empty
    assert run("dataset", "convert", "--to", "v2.0", dataset, tmp_path / "other").exit_code == 2


def test_convert_refuses_a_source_whose_parquets_lack_a_declared_feature(dataset, tmp_path):
    """Issue #32 point 7: the copy's info.json declared ``action`` while its data had none."""
    copy = tmp_path / "copy"
    shutil.copytree(dataset, copy)
    path = copy / "data/chunk-000/episode_000001.parquet"
    pq.write_table(pq.read_table(path).drop_columns(["action"]), path)
    result = run("dataset", "convert", "--to", "v3.0", copy, tmp_path / "v30")
    assert result.exit_code == 1
    assert "episode_000001.parquet lacks the column 'action'" in " ".join(result.output.split())
    assert not (tmp_path / "v30").exists()


def test_a_groot_mixture_needs_a_primary_dataset_at_weight_1(dataset, tmp_path):
    """GR00T N1.5's LeRobotMixtureDataset refuses weights that are all below 1.0 ("No primary dataset found")."""
    entries = [DatasetEntry(dataset, "W", True), DatasetEntry(dataset, "H", False)]
    path = tmp_path / "groot_mixture.json"
    export_groot_mixture(entries, [0.455, 0.545], path)
    assert problems_of(path) == []
    edit_json(path, lambda m: [d.update(weight=d["share"]) for d in m["datasets"]])  # plain shares: no 1.0
    (problem,) = problems_of(path)
    assert "none is exactly 1.0" in problem["message"]
    assert problem["needed_by"] == "Isaac-GR00T N1.5 LeRobotMixtureDataset"
    edit_json(path, lambda m: m["datasets"][0].update(path=str(tmp_path / "missing")))
    assert any("missing" in p["path"] for p in problems_of(path))
