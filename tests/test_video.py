"""H.264 encode/decode: frame-exact counts and timestamps, fidelity, range decoding, concatenation."""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np
import pytest

from handprior import fileio
from handprior.data import video

FPS = 20.0
MAX_MEAN_ABS_ERROR = 3.0
"""Codec tolerance on smooth synthetic 128×128 images, in grey levels (0..255)."""
MIN_PSNR_DB = 35.0
"""Every decoded frame's PSNR against its input must reach this."""


def smooth_frames(n: int, size: int = 128, phase: float = 0.0) -> np.ndarray:
    """Moving low-frequency colour gradients: what a renderer's shading looks like to the codec."""
    yy, xx = np.mgrid[0:size, 0:size] / size
    frames = np.empty((n, size, size, 3), dtype=np.uint8)
    for i in range(n):
        t = i / max(n, 1) + phase
        frames[i, ..., 0] = 127 + 90 * np.sin(2 * np.pi * (xx + t))
        frames[i, ..., 1] = 127 + 90 * np.cos(2 * np.pi * (yy - t))
        frames[i, ..., 2] = 100 + 60 * np.sin(2 * np.pi * (xx + yy + 2 * t))
    return frames


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(float) - b.astype(float)) ** 2)
    return float(10 * np.log10(255.0**2 / max(mse, 1e-12)))


def assert_within_codec_tolerance(decoded: np.ndarray, original: np.ndarray) -> None:
    assert decoded.shape == original.shape
    assert np.abs(decoded.astype(int) - original.astype(int)).mean() <= MAX_MEAN_ABS_ERROR
    assert min(psnr(d, o) for d, o in zip(decoded, original)) >= MIN_PSNR_DB


def test_round_trip_is_frame_exact_and_faithful(tmp_path: Path) -> None:
    frames = smooth_frames(47)
    path = tmp_path / "a.mp4"
    assert video.encode_video(path, iter(frames), FPS) == 47
    assert video.count_frames(path) == 47
    decoded = video.decode_frames(path)
    assert decoded.dtype == np.uint8
    assert_within_codec_tolerance(decoded, frames)
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == video.CODEC
        decoded_frames = list(container.decode(stream))
    assert [round(f.time * FPS, 6) for f in decoded_frames] == list(range(47))
    assert decoded_frames[0].key_frame
    assert decoded_frames[0].format.name == video.PIX_FMT
    assert not list(tmp_path.glob("*" + fileio.PARTIAL_SUFFIX))


def test_range_decoding_matches_full_decode(tmp_path: Path) -> None:
    path = tmp_path / "a.mp4"
    video.encode_video(path, smooth_frames(75), FPS)
    full = video.decode_frames(path)
    for first, stop in [(0, 75), (0, 1), (27, 53), (20, 40), (74, 75), (60, 75)]:
        part = video.decode_frames(path, first / FPS, stop / FPS)
        np.testing.assert_array_equal(part, full[first:stop])
    np.testing.assert_array_equal(video.decode_frames(path, start_s=33 / FPS), full[33:])
    np.testing.assert_array_equal(video.decode_frames(path, end_s=5 / FPS), full[:5])
    assert video.decode_frames(path, 80 / FPS, 90 / FPS).shape == (0, 128, 128, 3)


def test_concatenation_keeps_frames_bit_identical(tmp_path: Path) -> None:
    lengths = [30, 41, 17]
    paths = []
    for k, n in enumerate(lengths):
        paths.append(tmp_path / f"episode_{k}.mp4")
        video.encode_video(paths[-1], smooth_frames(n, phase=0.3 * k), FPS)
    out = tmp_path / "file-000.mp4"
    video.concatenate_videos(paths, out, FPS, lengths)
    assert video.count_frames(out) == sum(lengths)
    start = 0
    for path, n in zip(paths, lengths):
        episode = video.decode_frames(out, start / FPS, (start + n) / FPS)
        np.testing.assert_array_equal(episode, video.decode_frames(path))
        start += n


def test_concatenation_re_encodes_other_codecs(tmp_path: Path) -> None:
    frames = smooth_frames(10)
    foreign = tmp_path / "foreign.mp4"
    with av.open(str(foreign), "w") as container:
        stream = container.add_stream("mpeg4", rate=20)
        stream.width, stream.height, stream.pix_fmt = 128, 128, "yuv420p"
        stream.options = {"qscale": "2"}
        for frame in frames:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")))
        container.mux(stream.encode(None))
    ours = tmp_path / "ours.mp4"
    video.encode_video(ours, frames, FPS)
    out = tmp_path / "joined.mp4"
    video.concatenate_videos([ours, foreign], out, FPS, [10, 10])
    assert video.probe_codec(out) == video.CODEC
    joined = video.decode_frames(out)
    assert joined.shape[0] == 20
    assert_within_codec_tolerance(joined[:10], frames)
    assert_within_codec_tolerance(joined[10:], video.decode_frames(foreign))  # one more generation, same tolerance


@pytest.mark.parametrize(
    "frames, message",
    [
        ([], "no frames"),
        ([np.zeros((127, 128, 3), np.uint8)], "even"),
        ([np.zeros((128, 128, 3), np.float32)], "uint8"),
        ([np.zeros((128, 128, 3), np.uint8), np.zeros((64, 64, 3), np.uint8)], "frame 1"),
    ],
)
def test_bad_frames_are_refused_and_leave_nothing(tmp_path: Path, frames, message: str) -> None:
    path = tmp_path / "bad.mp4"
    with pytest.raises(ValueError, match=message) as info:
        video.encode_video(path, frames, FPS)
    assert str(path) in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_unreadable_files_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="missing.mp4"):
        video.decode_frames(tmp_path / "missing.mp4")
    garbage = tmp_path / "garbage.mp4"
    garbage.write_bytes(b"not a video" * 100)
    with pytest.raises(ValueError, match="garbage.mp4"):
        video.decode_frames(garbage)
    with pytest.raises(ValueError, match="garbage.mp4"):
        video.count_frames(garbage)
