"""``eval --record-video K``: which episodes get a video, what the video holds, and resuming a recording run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from handprior.cli import _register, app
from handprior.data.video import count_frames, decode_frames, probe_codec
from handprior.embodiment import DEFAULT_POSE
from handprior.evaluation import store
from handprior.evaluation.store import VIDEO_DIR
from handprior.evaluation.videos import selected
from handprior.metrics.cells import MetricParams
from handprior.rollout_video import BANNER_PX, RolloutVideo, running_h
from handprior.poses.posefile import Pose, PoseSet, save_pose_set

_register()
IMAGE = 32
MAX_STEPS = 120
STEPS_PER_QUERY = 8


def row(index: int, *, location: str = "left", success=True, stage="done", wrong_hand=False, status="ok") -> dict:
    return {"episode_id": f"{location}-{index}", "policy": "p", "pose": "s", "apple_location": location,
            "condition": "none", "episode_index": index, "status": status, "success": success, "stage": stage,
            "wrong_hand": wrong_hand}


def test_selection_keeps_k_per_cell_every_wrong_hand_and_the_first_of_every_failure():
    rows = [row(0), row(1), row(2, success=False, stage="reach"), row(3, success=False, stage="reach"),
            row(4, success=False, stage="transport", wrong_hand=True), row(5, success=False, stage="transport"),
            row(6, status="timeout", success=None, stage=None), row(7, status="timeout", success=None, stage=None),
            row(8, status="infeasible_pose", success=None, stage=None), row(0, location="right", success=False,
                                                                             stage="reach")]
    assert selected(rows, per_cell=1) == {"left-0", "left-2", "left-4", "left-6", "right-0"}
    assert selected(list(reversed(rows)), per_cell=1) == selected(rows, per_cell=1)
    assert selected(rows, per_cell=2) == {"left-0", "left-1", "left-2", "left-4", "left-6", "right-0"}


def test_running_h_follows_the_more_active_side():
    q = np.zeros((10, 28))
    a = np.zeros((10, 28))
    a[:5, :7] = 0.3  # the left arm moves first
    a[5:, 7:14] = 3.0  # then the right arm, much more
    h = running_h(q, a, np.ones(28), MetricParams())
    assert h[0] < -0.9 and h[4] < -0.9 and h[-1] > 0
    assert np.all(np.diff(h[5:]) > 0)


def test_the_overlay_scores_the_reports_window_and_holds_after_it():
    """The running H of a video is over the window ``handprior report`` uses by default (at the simulator's rate),
    and it stops changing when the window ends."""
    import inspect

    from handprior import CONTROL_HZ
    from handprior.cli.report import report

    report_window = inspect.signature(report).parameters["window"].default.default
    assert RolloutVideo(1).params == MetricParams.at_rate(CONTROL_HZ, report_window)
    q, a = np.zeros((12, 28)), np.zeros((12, 28))
    a[:, :7] = 0.3
    a[4:, 7:14] = np.linspace(0.5, 3.0, 8)[:, None]  # the right arm grows more active from step 4 on
    h = running_h(q, a, np.ones(28), MetricParams(window=6))
    assert np.all(np.diff(h[4:6]) > 0) and np.all(h[6:] == h[5])


@pytest.fixture(scope="module")
def poses(tmp_path_factory) -> Path:
    return save_pose_set(PoseSet([Pose("default", DEFAULT_POSE, {"method": "default"})]),
                         tmp_path_factory.mktemp("poses") / "poses.json")


def evaluate(poses: Path, out: Path, episodes: int, record: int = 1) -> None:
    args = ["eval", "--policy", "scripted", "--policy", "wrong=scripted?hand=left", "--poses", str(poses),
            "--locations", "left,right", "--episodes", str(episodes), "--workers", "1", "--max-steps", str(MAX_STEPS),
            "--steps-per-query", str(STEPS_PER_QUERY), "--image-size", str(IMAGE), "--no-representations",
            "--record-video", str(record), "--out", str(out)]
    result = CliRunner().invoke(app, args, catch_exceptions=False)
    assert result.exit_code == 0, result.output


def recorded(run: Path) -> set[str]:
    return {p.stem for p in (run / VIDEO_DIR).glob("*.mp4")}


@pytest.fixture(scope="module")
def fresh_run(poses, tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("fresh") / "run"
    evaluate(poses, run, episodes=2)
    return run


def test_videos_are_the_selection_of_the_committed_episodes(fresh_run):
    rows = store.read_episodes(fresh_run).to_pylist()
    wrong = {r["episode_id"] for r in rows if r["wrong_hand"]}
    assert wrong, "the left-handed expert crosses over for the right apple"
    assert recorded(fresh_run) == selected(rows, per_cell=1)
    assert wrong <= recorded(fresh_run)
    assert {r["episode_id"] for r in rows if r["episode_index"] == 0} <= recorded(fresh_run)


def test_a_video_tiles_the_three_cameras_under_a_banner_at_the_query_rate(fresh_run):
    rows = {r["episode_id"]: r for r in store.read_episodes(fresh_run).to_pylist()}
    for episode_id in sorted(recorded(fresh_run)):
        path = fresh_run / VIDEO_DIR / f"{episode_id}.mp4"
        assert probe_codec(path) == "h264"
        frames = decode_frames(path)
        assert frames.shape[1:] == (IMAGE + BANNER_PX, 3 * IMAGE, 3)
        assert count_frames(path) == -(-rows[episode_id]["n_steps"] // STEPS_PER_QUERY)
        banner, scene = frames[:, :BANNER_PX], frames[:, BANNER_PX:]
        assert banner.mean() < scene.mean() and banner.max() > 200, "light text on a dark banner"


def test_resuming_and_extending_a_recording_run_ends_with_the_videos_of_one_run(poses, fresh_run, tmp_path):
    run = tmp_path / "run"
    evaluate(poses, run, episodes=1)
    first = recorded(run)
    # A video left by a run killed after writing it but before committing its episode: rewritten or pruned.
    pending = sorted(set(store.committed_ids(fresh_run)) - set(store.committed_ids(run)))
    (run / VIDEO_DIR / f"{pending[0]}.mp4").write_bytes(b"not a video")
    evaluate(poses, run, episodes=2)
    assert recorded(run) == recorded(fresh_run)
    assert first <= recorded(run)
    for episode_id in recorded(run):
        assert (run / VIDEO_DIR / f"{episode_id}.mp4").read_bytes() == \
            (fresh_run / VIDEO_DIR / f"{episode_id}.mp4").read_bytes()
