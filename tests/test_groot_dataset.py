"""A dataset from ``handprior collect`` read the way Isaac-GR00T N1.5 reads it (tag ``n1.5-release``,
``gr00t/data/dataset.py``, ``LeRobotSingleDataset._get_metadata`` / ``_get_trajectories`` / ``_get_tasks``) with
its own, unchanged ``unitree_g1`` data config (``gr00t/experiment/data_config.py``). GR00T is not a dependency, so
the reads are written out here, each as GR00T does it; the closing note of issue #31 says how the real loader
was run on such a dataset.

Marked slow: the collection costs about 20 s of CPU (a minute on a busy machine) on top of test_collect.py's own;
the default suite checks the same files of a written dataset in test_writer.py and test_dataset_cli.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from handprior.data.check import check_dataset
from test_collect import collected, pose_file  # noqa: F401  (the small-collection fixture, reused)

pytestmark = pytest.mark.slow

UNITREE_G1 = {
    "video": ["video.rs_view"],
    "state": ["state.left_arm", "state.right_arm", "state.left_hand", "state.right_hand"],
    "action": ["action.left_arm", "action.right_arm", "action.left_hand", "action.right_hand"],
    "language": ["annotation.human.task_description"],
}
"""``UnitreeG1DataConfig``'s keys at n1.5-release."""
GROOT_STATS = {"min", "max", "mean", "std", "q01", "q99"}
"""``DatasetStatisticalValues``' required fields, validated for every stats.json entry."""


def test_every_state_and_action_stat_slices_by_the_unitree_g1_modality_slices(collected: Path) -> None:  # noqa: F811
    stats = json.loads((collected / "meta/stats.json").read_text())
    modality = json.loads((collected / "meta/modality.json").read_text())
    for key in UNITREE_G1["state"] + UNITREE_G1["action"]:
        group, name = key.split(".")
        part = modality[group][name]
        original = part.get("original_key", "observation.state" if group == "state" else "action")
        indices = np.arange(part["start"], part["end"])
        assert len(indices) == 7, key
        for stat_name, values in stats[original].items():  # GR00T: stat = np.array(...); stat[indices]
            sliced = np.array(values)[indices]
            assert sliced.shape == (7,), (key, stat_name)
        count = np.array(stats[original]["count"])[indices]
        assert (count == sum(json.loads(line)["length"] for line in open(collected / "meta/episodes.jsonl"))).all()


def test_every_stats_entry_has_what_groot_validates(collected: Path) -> None:  # noqa: F811
    stats = json.loads((collected / "meta/stats.json").read_text())
    info = json.loads((collected / "meta/info.json").read_text())
    cameras = [k for k, f in info["features"].items() if f["dtype"] == "video"]
    assert len(cameras) == 3 and set(cameras) <= set(stats)
    for feature, by_stat in stats.items():  # cameras included: one failing entry makes GR00T rewrite the file
        assert GROOT_STATS <= set(by_stat), feature
        assert (np.array(by_stat["q01"]) <= np.array(by_stat["q99"])).all(), feature


def test_jsonl_files_load_line_by_line_as_groot_reads_them(collected: Path) -> None:  # noqa: F811
    for name in ("episodes.jsonl", "tasks.jsonl"):
        with open(collected / "meta" / name) as f:
            rows = [json.loads(line) for line in f]  # a blank line raises JSONDecodeError here
        assert rows and all(isinstance(r, dict) for r in rows)
    with open(collected / "meta/episodes.jsonl") as f:
        assert [json.loads(line)["episode_index"] for line in f] == [0, 1, 2, 3]


def test_the_unitree_g1_video_and_language_keys_resolve(collected: Path) -> None:  # noqa: F811
    modality = json.loads((collected / "meta/modality.json").read_text())
    info = json.loads((collected / "meta/info.json").read_text())
    (video_key,) = UNITREE_G1["video"]
    original = modality["video"][video_key.split(".", 1)[1]]["original_key"]
    assert original == "observation.images.cam_high"  # rs_view is the G1's head camera
    feature = info["features"][original]
    height = feature["shape"][feature["names"].index("height")]
    width = feature["shape"][feature["names"].index("width")]
    assert (height, width) == (128, 128)
    assert "video_info" not in feature  # so GR00T reads channels and fps from "info"
    assert feature["info"]["video.channels"] == 3 and feature["info"]["video.fps"] == info["fps"]
    assert (collected / info["video_path"].format(episode_chunk=0, episode_index=0, video_key=original)).is_file()
    (language_key,) = UNITREE_G1["language"]
    assert language_key.split(".", 1)[1] in modality["annotation"]
    assert check_dataset(collected) == []
