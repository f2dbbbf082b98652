"""Training data in memory: every episode's frames and decoded video, and batches drawn by the mixture sampler.

The datasets of a training mixture are small (a few hundred episodes of 64 px video), so each episode's video is
decoded once, resized to the training image size and kept as uint8; a batch is then pure indexing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import torch

from handprior.data.lerobot import ACTION, STATE, DatasetError, open_dataset
from handprior.data.mixture import DatasetEntry
from handprior.data.v21 import video_key
from handprior.policies.builtin import Normalization, encode_instructions, resize_images
from handprior.policies.builtin_config import BuiltinConfig
from handprior.vocabulary import CAMERAS, HIGH_CAMERA


@dataclass
class LoadedDataset:
    """One dataset of the mixture, in memory.

    Attributes:
        entry: the ``--dataset`` it came from.
        states, actions: float32 (N, 28) radians, all episodes back to back.
        episode_starts: int64 (E + 1,): episode e is rows ``episode_starts[e]:episode_starts[e + 1]``.
        images: camera → uint8 (N, S, S, 3) for the cameras its camera format loads from disk (the wrist
            cameras of a Z dataset are not loaded: they are zeros).
        instructions: the distinct language instructions of its frames, sorted.
        frame_instruction: int64 (N,): each frame's position in ``instructions`` (``None``: no instructions).
    """

    entry: DatasetEntry
    states: np.ndarray
    actions: np.ndarray
    episode_starts: np.ndarray
    images: dict[str, np.ndarray]
    instructions: tuple[str, ...] = ()
    frame_instruction: np.ndarray | None = None

    @property
    def episode_lengths(self) -> list[int]:
        return np.diff(self.episode_starts).tolist()


def mixture_instructions(datasets: Sequence[LoadedDataset]) -> tuple[str, ...]:
    """The distinct instructions of a mixture, sorted; a model is task-conditioned when there are two or more."""
    return tuple(sorted({t for d in datasets for t in d.instructions}))


def _frame_instructions(dataset, frames: dict[str, np.ndarray]) -> list[str]:
    """Each frame's instruction: ``tasks.jsonl`` by its task_index, else its episode's first task ("" if none)."""
    first_task = {e["episode_index"]: (e.get("tasks") or [""])[0] for e in dataset.episodes}
    out = []
    for task_index, episode_index in zip(frames["task_index"].tolist(), frames["episode_index"].tolist()):
        text = dataset.tasks.get(task_index) if task_index >= 0 else None
        out.append(first_task.get(episode_index, "") if text is None else text)
    return out


def load_dataset(
    entry: DatasetEntry, image_size: int, on_episode: Callable[[], None] | None = None
) -> LoadedDataset:
    """Read ``entry``'s frames and decode its videos at ``image_size`` (S × S, resized with
    :func:`~handprior.policies.builtin.resize_images`); ``on_episode`` is called after each episode."""
    dataset = open_dataset(entry.path)
    frames = dataset.read_frames()
    cameras = CAMERAS if entry.camera_format == "W" else (HIGH_CAMERA,)
    images: dict[str, list[np.ndarray]] = {c: [] for c in cameras}
    lengths = []
    for episode in dataset.episodes:
        k, n = episode["episode_index"], episode["length"]
        for camera in cameras:
            video = dataset.video_frames(k, video_key(camera))
            if len(video) != n:
                raise DatasetError(f"{entry.path}: episode {k}: {camera} has {len(video)} frames, length is {n}")
            images[camera].append(resize_images(torch.from_numpy(video), image_size).numpy())
        lengths.append(n)
        if on_episode is not None:
            on_episode()
    texts = _frame_instructions(dataset, frames)
    instructions = tuple(sorted(set(texts) - {""}))
    if instructions and "" in texts:
        raise DatasetError(f"{entry.path}: some frames have an instruction (tasks.jsonl) and others none")
    position = {t: i for i, t in enumerate(instructions)}
    return LoadedDataset(
        entry=entry,
        states=frames[STATE],
        actions=frames[ACTION],
        episode_starts=np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
        images={c: np.concatenate(v) for c, v in images.items()},
        instructions=instructions,
        frame_instruction=np.array([position[t] for t in texts], np.int64) if instructions else None,
    )


def fit_normalization(datasets: Sequence[LoadedDataset]) -> Normalization:
    """Normalization over every frame of every dataset."""
    return Normalization.from_data(
        np.concatenate([d.states for d in datasets]).astype(np.float64),
        np.concatenate([d.actions for d in datasets]).astype(np.float64),
    )


def random_shift(images: np.ndarray, pad: int, rng: np.random.Generator) -> np.ndarray:
    """DrQ-style augmentation: each uint8 (B, S, S, 3) image padded by ``pad`` px (edge-replicated) and cropped
    back to S × S at a random offset in [0, 2·pad]² (i.e. shifted by up to ±pad px)."""
    if pad == 0:
        return images
    b, h, w, _ = images.shape
    padded = np.pad(images, ((0, 0), (pad, pad), (pad, pad), (0, 0)), mode="edge")
    dy, dx = rng.integers(0, 2 * pad + 1, size=(2, b))
    shifted = np.empty_like(images)
    for i, (y, x) in enumerate(zip(dy.tolist(), dx.tolist())):  # 8× faster than one fancy-indexing gather
        shifted[i] = padded[i, y:y + h, x:x + w]
    return shifted


@dataclass
class Batch:
    """Model inputs and targets: ``images`` camera → uint8 (B, S, S, 3); ``state`` normalized (B, 28);
    ``target`` normalized action chunk (B, chunk, 28); ``task`` int64 (B, L) instruction word ids for a
    task-conditioned model, else ``None``."""

    images: dict[str, torch.Tensor]
    state: torch.Tensor
    target: torch.Tensor
    task: torch.Tensor | None = None

    @property
    def members(self) -> int | None:
        """Members of an ensemble's batch (a member axis after the sample axis, :mod:`~handprior.training.ensemble`);
        ``None`` for a single model's."""
        return None if self.target.dim() == 3 else self.target.shape[1]

    def member(self, k: int) -> Batch:
        """Member k's batch of an ensemble's, laid out as a single run's (contiguous: the same kernels run)."""
        def take(x: torch.Tensor) -> torch.Tensor:
            return x[:, k].contiguous()

        task = None if self.task is None else take(self.task)
        return Batch({c: take(x) for c, x in self.images.items()}, take(self.state), take(self.target), task)

    def to(self, device: str) -> Batch:
        return self.rows(slice(None), device)

    def tensors(self) -> dict[str, torch.Tensor]:
        """Every tensor by a flat name (``image/<camera>``, ``state``, ``target``, ``task``), the inverse of
        :meth:`from_tensors`."""
        named = {f"image/{c}": x for c, x in self.images.items()}
        named.update(state=self.state, target=self.target)
        if self.task is not None:
            named["task"] = self.task
        return named

    @classmethod
    def from_tensors(cls, named: dict[str, torch.Tensor]) -> Batch:
        """The batch whose :meth:`tensors` are ``named``."""
        images = {name.split("/", 1)[1]: x for name, x in named.items() if name.startswith("image/")}
        return cls(images, named["state"], named["target"], named.get("task"))

    def rows(self, index: slice, device: str | None = None) -> Batch:
        """The rows ``index`` (e.g. one worker's shard), optionally moved to ``device``."""
        def take(x: torch.Tensor) -> torch.Tensor:
            return x[index] if device is None else x[index].to(device)

        task = None if self.task is None else take(self.task)
        return Batch({c: take(x) for c, x in self.images.items()}, take(self.state), take(self.target), task)


class BatchMaker:
    """Turns sampler draws (dataset, episode, frame) into a :class:`Batch`.

    The target of frame t is the chunk of actions a_t … a_{t+chunk−1} of its episode, the last action repeated
    past the episode's end. Images of cameras a dataset does not load are zeros. With a task-conditioned
    ``model_config``, each sample's instruction is encoded in its vocabulary.
    """

    def __init__(
        self,
        datasets: Sequence[LoadedDataset],
        cameras: Sequence[str],
        chunk: int,
        normalization: Normalization,
        image_size: int,
        shift: int,
        model_config: BuiltinConfig | None = None,
    ) -> None:
        self.datasets = list(datasets)
        self._tasks = None
        if model_config is not None and model_config.task_conditioned:
            encoded = encode_instructions(model_config, model_config.instructions)
            position = {t: i for i, t in enumerate(model_config.instructions)}
            self._tasks = [encoded[[position[t] for t in d.instructions]] for d in self.datasets]
        self.cameras = tuple(cameras)
        self.chunk = int(chunk)
        self.image_size = int(image_size)
        self.shift = int(shift)
        n = normalization
        self._state = (n.state_mean.astype(np.float32), n.state_std.astype(np.float32))
        self._action = (n.action_mean.astype(np.float32), n.action_std.astype(np.float32))

    def make(self, draws: np.ndarray, rng: np.random.Generator) -> Batch:
        """``draws``: int (B, 3) from :meth:`MixtureSampler.draw`; ``rng`` draws the image shifts."""
        b, s = len(draws), self.image_size
        states = np.empty((b, self._state[0].size), np.float32)
        targets = np.empty((b, self.chunk, self._action[0].size), np.float32)
        images = {c: np.zeros((b, s, s, 3), np.uint8) for c in self.cameras}
        task = None if self._tasks is None else torch.zeros((b, self._tasks[0].shape[1]), dtype=torch.int64)
        for d, dataset in enumerate(self.datasets):
            rows = np.flatnonzero(draws[:, 0] == d)
            if not len(rows):
                continue
            episodes, frames = draws[rows, 1], draws[rows, 2]
            start, end = dataset.episode_starts[episodes], dataset.episode_starts[episodes + 1]
            index = start + frames
            future = np.minimum(index[:, None] + np.arange(self.chunk), end[:, None] - 1)
            states[rows] = dataset.states[index]
            targets[rows] = dataset.actions[future]
            for camera, video in dataset.images.items():
                images[camera][rows] = video[index]
            if task is not None:
                task[rows] = self._tasks[d][dataset.frame_instruction[index]]
        return Batch(
            images={c: torch.from_numpy(random_shift(x, self.shift, rng)) for c, x in images.items()},
            state=torch.from_numpy((states - self._state[0]) / self._state[1]),
            target=torch.from_numpy((targets - self._action[0]) / self._action[1]),
            task=task,
        )


def frame_counts(datasets: Sequence[LoadedDataset]) -> list[int]:
    return [int(d.episode_starts[-1]) for d in datasets]

