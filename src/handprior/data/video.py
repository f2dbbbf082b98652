"""Frame-exact H.264 video files for LeRobot datasets (PyAV).

Every file this module writes holds one video stream in which frame ``i`` has the presentation timestamp
``i / fps`` seconds: no B-frames (decode order = display order, no edit lists) and the first frame is a
keyframe, so that files can be concatenated without re-encoding and any frame can be found by its timestamp.
A keyframe follows every :data:`KEYFRAME_INTERVAL_S` seconds, which bounds the work of a seek.

Encoding is lossy. On smooth, strongly coloured 128×128 test images the decoded frames differ from the input by
a mean absolute error of about 2 grey levels (PSNR ≈ 38 dB), most of it from yuv420p's half-resolution chroma
rather than from :data:`CRF`; ``tests/test_video.py`` holds every frame to ≤ 3 and ≥ 35 dB.
"""

from __future__ import annotations

from contextlib import contextmanager
from fractions import Fraction
from pathlib import Path
from typing import Iterable, Iterator

import av
import numpy as np

from handprior.errors import InputError
from handprior import fileio

CODEC = "h264"
"""Codec name as LeRobot records it in ``info.json`` (``video.codec``)."""
ENCODER = "libx264"
PIX_FMT = "yuv420p"
CRF = 16
"""x264 constant rate factor: lower is higher fidelity. 16 keeps 128 px renders visually lossless."""
PRESET = "fast"
"""x264 speed preset. "veryfast" takes 0.25 ms of CPU per frame against 0.47 ms for "fast" on 125 frames of 64 px,
but on rendered wrist frames its mean error exceeds the dataset's fidelity bound (3.27 > 3.0 grey levels,
tests/test_video.py), so datasets keep "fast"."""
KEYFRAME_INTERVAL_S = 1.0
"""At most this many seconds between keyframes (plus every file starts with one)."""
def fps_fraction(fps: float) -> Fraction:
    """``fps`` (frames per second) as an exact fraction (20.0 → 20, 29.97 → 2997/100)."""
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    return Fraction(fps).limit_denominator(1001)


def encode_video(path: str | Path, frames: Iterable[np.ndarray], fps: float, crf: int = CRF,
                 durable: bool = True) -> int:
    """Encode RGB frames into an H.264 MP4 at ``path``; returns the number of frames written.

    Args:
        path: destination ``.mp4``. Written with :func:`handprior.fileio.atomic_path` (temporary file, fsync,
            rename), so a crash never leaves a truncated file under ``path``.
        frames: uint8 arrays of shape (H, W, 3), RGB; H and W even (yuv420p), the same for every frame.
        fps: frame rate in frames per second; frame ``i`` gets timestamp ``i / fps`` s.
        crf: x264 constant rate factor (:data:`CRF` for datasets; rollout videos for people use more).
        durable: fsync the file and its directory (:func:`handprior.fileio.atomic_path`); ``False`` for a scratch
            file published later by a durable move.

    Raises:
        ValueError: naming ``path`` and the frame, for an empty sequence, a wrong dtype/shape or odd size.
    """
    path = Path(path)
    rate = fps_fraction(fps)
    count = 0
    with fileio.atomic_path(path, durable) as tmp:
        with av.open(str(tmp), mode="w", format="mp4") as container:
            stream = None
            for frame in frames:
                frame = np.asarray(frame)
                if stream is None:
                    _check_first_frame(path, frame)
                    height, width = frame.shape[:2]
                    stream = _add_h264_stream(container, rate, width, height, crf)
                elif frame.shape != (height, width, 3) or frame.dtype != np.uint8:
                    raise ValueError(
                        f"{path}: frame {count} is {frame.dtype} {frame.shape}; "
                        f"expected uint8 {(height, width, 3)} like frame 0"
                    )
                video_frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="rgb24")
                video_frame.pts = count
                container.mux(stream.encode(video_frame))
                count += 1
            if stream is None:
                raise ValueError(f"{path}: no frames to encode")
            container.mux(stream.encode(None))
    return count


def _check_first_frame(path: Path, frame: np.ndarray) -> None:
    if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"{path}: frames must be uint8 (H, W, 3) RGB, got {frame.dtype} {frame.shape}")
    if frame.shape[0] % 2 or frame.shape[1] % 2:
        raise ValueError(f"{path}: frame size {frame.shape[1]}×{frame.shape[0]} must be even for {PIX_FMT}")


def _add_h264_stream(container, rate: Fraction, width: int, height: int, crf: int = CRF):
    keyframe_interval = max(1, round(float(rate) * KEYFRAME_INTERVAL_S))
    stream = container.add_stream(
        ENCODER,
        rate=rate,
        options={
            "crf": str(crf),
            "preset": PRESET,
            "bf": "0",
            "g": str(keyframe_interval),
            "keyint_min": str(keyframe_interval),
            "threads": "1",
        },
    )
    stream.width = width
    stream.height = height
    stream.pix_fmt = PIX_FMT
    stream.time_base = 1 / rate
    stream.codec_context.time_base = 1 / rate
    return stream


@contextmanager
def _open_video(path: Path) -> Iterator[tuple[av.container.InputContainer, av.video.stream.VideoStream]]:
    """The container and first video stream of ``path``; errors name the file."""
    if not path.is_file():
        raise FileNotFoundError(f"video file {path} does not exist")
    with av.open(str(path)) as container:
        if not container.streams.video:
            raise InputError(f"{path}: no video stream")
        yield container, container.streams.video[0]


def decode_frames(path: str | Path, start_s: float | None = None, end_s: float | None = None) -> np.ndarray:
    """Decode the frames whose timestamps lie in ``[start_s, end_s)`` seconds as uint8 (n, H, W, 3) RGB.

    ``None`` means the start / the end of the file. Timestamps are compared with a tolerance of half a frame
    period, so ``start_s = k / fps`` selects frame ``k`` exactly. Used for LeRobot v3.0 files that hold several
    episodes one after another (an episode spans ``[from_timestamp, to_timestamp)``).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: ``path`` holds no video stream or cannot be decoded (the message names the file).
    """
    path = Path(path)
    try:
        with _open_video(path) as (container, stream):
            tolerance_s = 0.5 / float(stream.average_rate or stream.guessed_rate or 1000)
            lo = -np.inf if start_s is None else start_s - tolerance_s
            hi = np.inf if end_s is None else end_s - tolerance_s
            if start_s is not None and start_s > tolerance_s:
                # backward=True lands on the last keyframe at or before the target; decode forward from there.
                container.seek(int(lo / stream.time_base), stream=stream, backward=True, any_frame=False)
            frames = []
            for frame in container.decode(stream):
                t = frame.time
                if t < lo:
                    continue
                if t >= hi:
                    break
                frames.append(frame.to_ndarray(format="rgb24"))
            if frames:
                return np.stack(frames)
            return np.zeros((0, stream.height, stream.width, 3), dtype=np.uint8)
    except av.FFmpegError as exc:
        raise InputError(f"{path}: cannot decode video ({exc})") from exc


def count_frames(path: str | Path) -> int:
    """Number of frames in the first video stream of ``path``, from the container index or by demuxing."""
    path = Path(path)
    try:
        with _open_video(path) as (container, stream):
            if stream.frames:
                return int(stream.frames)
            return sum(1 for packet in container.demux(stream) if packet.size)
    except av.FFmpegError as exc:
        raise InputError(f"{path}: cannot read video ({exc})") from exc


def probe_codec(path: str | Path) -> str:
    """Codec name of the first video stream of ``path`` (``"h264"``, ``"av1"``, …)."""
    with av.open(str(path)) as container:
        return container.streams.video[0].codec_context.name


def concatenate_videos(paths: list[Path], out_path: Path, fps: float, frame_counts: list[int]) -> None:
    """Write the videos ``paths`` one after another into ``out_path`` (the v3.0 multi-episode file).

    Video ``k`` starts at ``sum(frame_counts[:k]) / fps`` seconds in the output. Files that share codec
    parameters and have no B-frames (everything :func:`encode_video` writes) are remuxed packet by packet,
    which keeps the frames bit-identical; otherwise every frame is decoded and re-encoded.
    """
    rate = fps_fraction(fps)
    with fileio.atomic_path(out_path) as tmp:
        if _remuxable(paths):
            _remux(paths, tmp, rate, frame_counts)
        else:
            encode_video(tmp, (frame for p in paths for frame in decode_frames(p)), fps, durable=False)


def _remuxable(paths: list[Path]) -> bool:
    signatures = set()
    for p in paths:
        with av.open(str(p)) as container:
            if not container.streams.video:
                raise InputError(f"{p}: no video stream")
            cc = container.streams.video[0].codec_context
            if cc.has_b_frames or cc.max_b_frames:
                return False
            pix_fmt = cc.format.name if cc.format else None
            signatures.add((cc.name, cc.width, cc.height, pix_fmt, bytes(cc.extradata or b"")))
    return len(signatures) == 1


def _remux(paths: list[Path], out_path: Path, rate: Fraction, frame_counts: list[int]) -> None:
    with av.open(str(out_path), mode="w", format="mp4") as output:
        out_stream = None
        start_frame = 0
        for p, n in zip(paths, frame_counts, strict=True):
            with av.open(str(p)) as source:
                in_stream = source.streams.video[0]
                if out_stream is None:
                    out_stream = output.add_stream_from_template(in_stream)
                offset = round(Fraction(start_frame) / rate / in_stream.time_base)
                for packet in source.demux(in_stream):
                    if packet.dts is None:  # the demuxer's end-of-stream flush packet
                        continue
                    packet.pts += offset
                    packet.dts += offset
                    packet.stream = out_stream
                    output.mux(packet)
            start_frame += n
