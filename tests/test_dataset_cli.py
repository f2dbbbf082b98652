"""``handprior dataset convert`` and ``handprior dataset check`` on small written datasets (no simulator)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.data.stats import QUANTILE_KEYS
from handprior.data.writer import DatasetWriter

CAMERAS = ("cam_high", "cam_left_wrist", "cam_right_wrist")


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


def run(*args):
    _register()
    return CliRunner().invoke(app, [str(a) for a in args])


def test_a_fresh_dataset_passes_and_stats_json_has_the_six_stats(dataset):
    result = run("dataset", "check", dataset, "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout) == {"dataset": str(dataset), "ok": True, "problems": []}
    stats = json.loads((dataset / "meta/stats.json").read_text())
    for feature in ("observation.state", "action"):
        assert {"min", "max", "mean", "std", "q01", "q99"} <= set(stats[feature])


def test_check_names_what_a_loader_would_miss(dataset, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(dataset, broken)
    (broken / "meta/stats.json").unlink()
    modality = json.loads((broken / "meta/modality.json").read_text())
    modality["state"]["left_arm"]["end"] = 40
    (broken / "meta/modality.json").write_text(json.dumps(modality))
    result = run("dataset", "check", broken)
    assert result.exit_code == 1
    assert "meta/stats.json: missing" in result.output and "GR00T" in result.output
    assert "state.left_arm" in result.output


def test_convert_to_v30_writes_the_per_episode_quantile_columns(dataset, tmp_path):
    dst = tmp_path / "v30"
    result = run("dataset", "convert", "--to", "v3.0", dataset, dst)
    assert result.exit_code == 0, result.output
    columns = set(pq.read_schema(dst / "meta/episodes/chunk-000/file-000.parquet").names)
    for feature in ("observation.state", "action", "observation.images.cam_high", "timestamp", "index"):
        assert {f"stats/{feature}/{q}" for q in QUANTILE_KEYS} <= columns, feature
    assert run("dataset", "check", dst).exit_code == 0
    assert run("dataset", "convert", "--to", "v3.0", dataset, dst).exit_code == 1  # not empty
    assert run("dataset", "convert", "--to", "v2.0", dataset, tmp_path / "other").exit_code == 2
