"""Training mixtures: which datasets, which cameras, and in which proportions (the paper's Table "Training
configurations").

``handprior train --dataset DIR[:H|W|Z] [--dataset DIR2[:Z]] [--sim-ratio 0.455]`` becomes:

* one :class:`DatasetEntry` per ``--dataset`` (:func:`parse_dataset_args`). Camera formats: **H** the head
  camera only; **W** head + both wrist cameras; **Z** head camera plus all-zero wrist images, for a dataset
  recorded without wrist cameras mixed with one that has them (the paper's C1/C2/E). Without a suffix: W if the
  dataset has both wrist videos, else H. The first ``--dataset`` is the target task (the paper's P_sim).
* per-dataset weights (:func:`mixture_weights`): *natural* — proportional to frame counts — or, with a sim
  ratio α, the target-task datasets share α and the others 1 − α, each group split by frame count.
* a seeded :class:`MixtureSampler` that draws (dataset, episode, frame) triples in exactly those proportions.
* :func:`apply_camera_format`, which turns one item's camera images into what the format allows.

Frame access (decoding) is the dataset reader's job; this module only needs frame counts.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Mapping, Sequence

import numpy as np

from handprior.errors import InputError
from handprior import fileio
from handprior.data.v21 import INFO, MODALITY, modality_json, video_key
from handprior.vocabulary import CAMERAS, HIGH_CAMERA, WRIST_CAMERAS

CameraFormat = Literal["H", "W", "Z"]
CAMERA_FORMATS: tuple[CameraFormat, ...] = ("H", "W", "Z")
MIXTURE_SCHEMA = "handprior.mixture/1"
GROOT_MIXTURE_SCHEMA = "handprior.groot_mixture/1"


@dataclass(frozen=True)
class DatasetEntry:
    """One ``--dataset`` of a mixture.

    Attributes:
        path: the LeRobot dataset directory.
        camera_format: ``H``, ``W`` or ``Z`` (see the module docstring).
        target_task: whether the dataset belongs to the target task, whose share a sim ratio α fixes.
    """

    path: Path
    camera_format: CameraFormat
    target_task: bool

    @classmethod
    def parse(cls, spec: str, target_task: bool, has_wrist: bool | None = None) -> DatasetEntry:
        """Parse ``DIR`` or ``DIR:H|W|Z``.

        ``has_wrist`` says whether the dataset has both wrist cameras; ``None`` reads it from the dataset's
        ``meta/info.json``. It decides the default format and refuses ``W`` for a dataset without them.
        """
        path_text, _, suffix = spec.rpartition(":")
        if path_text and suffix.upper() not in CAMERA_FORMATS and Path(path_text).is_dir() and not Path(spec).exists():
            raise InputError(f"--dataset {spec}: unknown camera format {suffix!r}; use {path_text}:H, :W or :Z")
        if not path_text or suffix.upper() not in CAMERA_FORMATS:
            path_text, suffix = spec, ""
        path = Path(path_text)
        if has_wrist is None:
            has_wrist = dataset_has_wrist(path)
        camera_format = suffix.upper() or ("W" if has_wrist else "H")
        if camera_format == "W" and not has_wrist:
            raise InputError(
                f"--dataset {spec}: {path} has no {' / '.join(WRIST_CAMERAS)} videos; use :H (head camera only) "
                "or :Z (zero-filled wrist images)"
            )
        return cls(path, camera_format, target_task)


def parse_dataset_args(specs: Sequence[str]) -> list[DatasetEntry]:
    """``--dataset`` values in command-line order; the first is the target task, the rest are not."""
    if not specs:
        raise InputError("a mixture needs at least one --dataset")
    return [DatasetEntry.parse(spec, target_task=(i == 0)) for i, spec in enumerate(specs)]


def dataset_has_wrist(path: str | Path) -> bool:
    """Whether the dataset at ``path`` declares both wrist cameras (video or image features) in ``info.json``."""
    info_path = Path(path) / INFO
    if not info_path.is_file():
        raise InputError(f"--dataset {path}: no {INFO}; not a LeRobot dataset")
    try:
        info = json.loads(info_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{info_path} is not valid JSON ({exc})") from exc
    features = info.get("features", {}) if isinstance(info, dict) else None
    if not isinstance(features, dict) or not all(isinstance(f, dict) for f in features.values()):
        raise InputError(f"{info_path}: expected a JSON object whose 'features' maps names to objects")
    return all(features.get(video_key(c), {}).get("dtype") in ("video", "image") for c in WRIST_CAMERAS)


def mixture_weights(
    entries: Sequence[DatasetEntry], frame_counts: Sequence[int], sim_ratio: float | None = None
) -> list[float]:
    """Per-dataset sampling probabilities (sum 1), in the order of ``entries``.

    Args:
        entries: the datasets.
        frame_counts: frames per dataset (every episode's every frame), same order.
        sim_ratio: ``None`` for the natural ratio (weight ∝ frame count). Otherwise α in [0, 1]: the target-task
            datasets together get α, the others 1 − α, each group split in proportion to frame counts.
    """
    counts = np.asarray(frame_counts, dtype=float)
    if len(counts) != len(entries):
        raise ValueError(f"{len(entries)} datasets but {len(counts)} frame counts")
    for entry, count in zip(entries, counts):
        if not count > 0:
            raise InputError(f"--dataset {entry.path}: has no frames")
    if sim_ratio is None:
        return (counts / counts.sum()).tolist()
    if not 0.0 <= sim_ratio <= 1.0:
        raise InputError(f"--sim-ratio {sim_ratio}: must lie in [0, 1]")
    target = np.array([e.target_task for e in entries])
    if sim_ratio > 0 and not target.any():
        raise InputError(f"--sim-ratio {sim_ratio}: no dataset is marked as the target task")
    if sim_ratio < 1 and target.all():
        raise InputError(f"--sim-ratio {sim_ratio}: every dataset is the target task; add a non-target dataset")
    weights = np.zeros(len(counts))
    for mask, share in ((target, sim_ratio), (~target, 1.0 - sim_ratio)):
        if mask.any():
            weights[mask] = share * counts[mask] / counts[mask].sum()
    return weights.tolist()


def effective_weights(
    entries: Sequence[DatasetEntry], frame_counts: Sequence[int], sim_ratio: float | None = None
) -> dict:
    """The mixture as JSON-ready data: per dataset its frames, natural share and effective weight."""
    weights = mixture_weights(entries, frame_counts, sim_ratio)
    natural = mixture_weights(entries, frame_counts)
    return {
        "schema": MIXTURE_SCHEMA,
        "mode": "natural" if sim_ratio is None else "reweighted",
        "sim_ratio": sim_ratio,
        "target_share": sum(w for e, w in zip(entries, weights) if e.target_task),
        "natural_target_share": sum(w for e, w in zip(entries, natural) if e.target_task),
        "datasets": [
            {
                "path": str(e.path),
                "camera_format": e.camera_format,
                "target_task": e.target_task,
                "frames": int(n),
                "natural_share": nat,
                "weight": w,
            }
            for e, n, nat, w in zip(entries, frame_counts, natural, weights)
        ],
    }


def format_effective_weights(report: dict) -> str:
    """A few lines for the terminal: one per dataset, then the target task's share."""
    ratio = "" if report["sim_ratio"] is None else f", sim ratio α = {report['sim_ratio']:g}"
    lines = [f"mixture ({report['mode']}{ratio})"]
    for d in report["datasets"]:
        lines.append(
            f"  {d['weight']:7.2%}  {d['path']}:{d['camera_format']}  {d['frames']} frames"
            f"  (natural {d['natural_share']:.2%}{', target task' if d['target_task'] else ''})"
        )
    lines.append(
        f"  target-task share {report['target_share']:.2%} (natural {report['natural_target_share']:.2%})"
    )
    return "\n".join(lines)


def save_effective_weights(report: dict, path: str | Path) -> Path:
    """Write :func:`effective_weights` output as JSON to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fileio.write_json(path, report)
    return path


class MixtureSampler:
    """Seeded draws of (dataset, episode, frame) with per-dataset proportions equal to ``weights``.

    Draws come in blocks of ``block_size``: in each block every dataset gets its quota, so that after every
    block its cumulative count is within one draw of ``weight × draws``; the block is then shuffled. Within a
    dataset every frame is equally likely (episodes count by their length). The stream depends only on
    ``seed``, not on how it is split into :meth:`draw` calls.

    Args:
        episode_lengths: per dataset, the frame count of each of its episodes; ``episode`` in a draw is a
            position in this list (for handprior datasets, the episode_index).
        weights: per-dataset probabilities, e.g. from :func:`mixture_weights`.
        seed: the random seed.
        block_size: draws per stratified block.
    """

    def __init__(
        self, episode_lengths: Sequence[Sequence[int]], weights: Sequence[float], seed: int, block_size: int = 1000
    ) -> None:
        self._weights = np.asarray(weights, dtype=float)
        if len(self._weights) != len(episode_lengths):
            raise ValueError(f"{len(episode_lengths)} datasets but {len(self._weights)} weights")
        if np.any(self._weights < 0) or not np.isclose(self._weights.sum(), 1.0):
            raise ValueError(f"weights must be non-negative and sum to 1, got {self._weights.tolist()}")
        self._episode_starts = []
        for d, lengths in enumerate(episode_lengths):
            lengths = np.asarray(lengths, dtype=np.int64)
            if self._weights[d] > 0 and (len(lengths) == 0 or np.any(lengths <= 0)):
                raise ValueError(f"dataset {d} has an empty episode or no episodes")
            self._episode_starts.append(np.concatenate([[0], np.cumsum(lengths)]))
        self._rng = np.random.default_rng(seed)
        self._block_size = block_size
        self._counts = np.zeros(len(self._weights), dtype=np.int64)
        self._buffer = np.zeros((0, 3), dtype=np.int64)

    def draw(self, n: int) -> np.ndarray:
        """The next ``n`` draws as an int64 array (n, 3): columns dataset, episode, frame."""
        while len(self._buffer) < n:
            self._buffer = np.concatenate([self._buffer, self._next_block()])
        out, self._buffer = self._buffer[:n], self._buffer[n:]
        return out

    def _next_block(self) -> np.ndarray:
        quotas = self._block_quotas()
        self._counts += quotas
        datasets = np.repeat(np.arange(len(quotas)), quotas)
        self._rng.shuffle(datasets)
        block = np.empty((len(datasets), 3), dtype=np.int64)
        block[:, 0] = datasets
        for d in np.flatnonzero(quotas):
            rows = datasets == d
            starts = self._episode_starts[d]
            flat = self._rng.integers(0, starts[-1], size=int(quotas[d]))
            episodes = np.searchsorted(starts, flat, side="right") - 1
            block[rows, 1] = episodes
            block[rows, 2] = flat - starts[episodes]
        return block

    def _block_quotas(self) -> np.ndarray:
        """Draws per dataset in the next block: the largest-remainder rounding of what each is owed."""
        owed = (self._counts.sum() + self._block_size) * self._weights - self._counts
        owed = np.maximum(owed, 0.0)
        owed *= self._block_size / owed.sum()
        quotas = np.floor(owed).astype(np.int64)
        shortfall = self._block_size - int(quotas.sum())
        quotas[np.argsort(quotas - owed, kind="stable")[:shortfall]] += 1
        return quotas


def apply_camera_format(images: Mapping[str, np.ndarray], camera_format: CameraFormat) -> dict[str, np.ndarray]:
    """The camera images a training item gets under ``camera_format`` (pure; the input is not modified).

    ``images`` maps camera keys to images (any shape, e.g. (H, W, 3) or (T, H, W, 3)); keys are either camera
    names (``cam_high``) or LeRobot feature keys (``observation.images.cam_high``), and the output uses the same
    style. H → only the head camera. W → head and both wrist cameras (which must be present). Z → the head
    camera unchanged plus all-zero wrist images (shaped like the wrist image if present, else like the head
    image).
    """
    if camera_format not in CAMERA_FORMATS:
        raise InputError(f"camera format {camera_format!r}: use one of {', '.join(CAMERA_FORMATS)}")
    prefix = next((p for p in ("", video_key("")) if p + HIGH_CAMERA in images), None)
    if prefix is None:
        raise ValueError(f"images lack the head camera {HIGH_CAMERA!r}; keys: {sorted(images)}")
    high = images[prefix + HIGH_CAMERA]
    out = {prefix + HIGH_CAMERA: high}
    if camera_format == "H":
        return out
    for camera in WRIST_CAMERAS:
        key = prefix + camera
        if camera_format == "Z":
            out[key] = np.zeros_like(images.get(key, high))
        elif key in images:
            out[key] = images[key]
        else:
            raise ValueError(f"camera format W needs {key!r}; keys: {sorted(images)} (use Z to zero-fill)")
    return out


def format_cameras(camera_format: CameraFormat) -> tuple[str, ...]:
    """Camera names a training item has under ``camera_format`` (Z includes the zero-filled wrists)."""
    return (HIGH_CAMERA,) if camera_format == "H" else CAMERAS


def export_groot_mixture(entries: Sequence[DatasetEntry], weights: Sequence[float], out_path: str | Path) -> dict:
    """Write a JSON description of the mixture for fine-tuning GR00T elsewhere; returns what was written.

    Per dataset: its absolute path, its mix ratio ``share`` (the probability that a sample comes from it), its
    GR00T ``weight`` (the share divided by the largest share, so that the dataset with the largest share has
    exactly 1.0: GR00T N1.5's ``LeRobotMixtureDataset`` normalises the weights itself, needs a "primary" dataset
    whose weight is 1.0 and counts an epoch as that dataset's length over its share; to be used with
    ``balance_dataset_weights=False``, which keeps GR00T from rescaling them by size), its camera format, the video keys to
    load, the wrist keys that must be fed as zeros (format Z; GR00T has no such option, so the user supplies
    black frames) and its ``meta/modality.json`` (generated from the 28-D layout if the dataset has none)
    with the video section reduced to the cameras the format loads from disk.
    """
    if len(weights) != len(entries):
        raise ValueError(f"{len(entries)} datasets but {len(weights)} weights")
    largest = max(weights, default=0.0)
    if not largest > 0 or min(weights) < 0:
        raise InputError(f"weights {list(weights)}: need non-negative weights, one of them positive")
    datasets = []
    for entry, weight in zip(entries, weights):
        modality_path = entry.path / MODALITY
        if modality_path.is_file():
            modality = json.loads(modality_path.read_text())
        else:
            modality = modality_json(format_cameras("W") if entry.camera_format == "W" else (HIGH_CAMERA,))
        loaded = (HIGH_CAMERA,) if entry.camera_format in ("H", "Z") else format_cameras("W")
        modality["video"] = {
            name: spec for name, spec in modality.get("video", {}).items()
            if spec.get("original_key") in {video_key(c) for c in loaded}
        }
        datasets.append(
            {
                "path": str(entry.path.resolve()),
                "share": float(weight),
                "weight": float(weight) / float(largest),  # x / x is exactly 1.0: the primary dataset
                "camera_format": entry.camera_format,
                "target_task": entry.target_task,
                "video_keys": list(format_cameras(entry.camera_format)),
                "zero_filled_video": list(WRIST_CAMERAS) if entry.camera_format == "Z" else [],
                "modality": modality,
            }
        )
    export = {"schema": GROOT_MIXTURE_SCHEMA, "balance_dataset_weights": False, "datasets": datasets}
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fileio.write_json(out_path, export)
    return export
