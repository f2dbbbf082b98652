"""The built-in vision policy: small per-camera CNNs + a state token, fused by a small transformer, predicting a
chunk of absolute 28-D joint targets. Trainable on a CPU (``handprior train``, see ``docs/builtin_policy.md``).

Architecture (shapes for a batch of B; ``C`` cameras, image size S×S, ``d`` = :attr:`BuiltinConfig.token_dim`)::

    camera c: uint8 (B, S, S, 3) → resize to S if needed → /255 − 0.5 → CNN_c (4 strided 3×3 convs, GroupNorm,
              ReLU or GELU: ``activation``) → flatten → Linear → visual feature (B, visual_dim) → Linear → visual
              token (B, d)
    state:    float (B, 28) radians → (q − mean) / std → MLP → state token (B, d)
    task:     (task-conditioned checkpoints only) instruction → lower-case words → ids in the checkpoint's
              vocabulary → mean of learned word embeddings → task token (B, d)
    fusion:   [readout, state, task?, visual tokens…] + type embeddings → TransformerEncoder (pre-LN, no dropout)
              → readout output = the fused token (B, d)
    head:     MLP(fused token) → normalized chunk (B, chunk, 28) → × std + mean → absolute targets, radians

A checkpoint directory holds ``model.safetensors`` (weights), ``config.json``
(:class:`~handprior.policies.builtin_config.BuiltinConfig`, torch-free), ``normalization.json``
(:class:`Normalization`), ``mixture.json`` (the training mixture) and, written by the trainer, ``training_state.pt``.
:class:`BuiltinPolicy` is the adapter the evaluation engine runs (``--policy builtin:CKPT_DIR``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from safetensors.torch import load_file, save_file
from torch import nn

from handprior.errors import InputError
from handprior import fileio
from handprior.embodiment import DOF
from handprior.policies.builtin_config import BuiltinConfig
from handprior.vocabulary import HIGH_CAMERA, MIXTURE_FILE

CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
NORMALIZATION_FILE = "normalization.json"
NORMALIZATION_SCHEMA = "handprior.normalization/1"
OBSERVATION_TASK = "task"
"""Observation key of the language instruction (a str), read by task-conditioned checkpoints."""
CNN_ACTIVATIONS = {"relu": nn.ReLU, "gelu": nn.GELU}
"""The CNNs' nonlinearity by :attr:`BuiltinConfig.activation` (one module per name of
:data:`~handprior.policies.builtin_config.ACTIVATIONS`)."""
STD_FLOOR = 0.02
"""Smallest per-joint std (radians) used for normalization, so that a joint that hardly moves in the data (an
idle hand's finger) is not blown up by a tiny deviation at inference."""


@dataclass(frozen=True)
class Normalization:
    """Per-joint mean and std (radians, 28 each) of the state and of the action, over the training frames."""

    state_mean: np.ndarray
    state_std: np.ndarray
    action_mean: np.ndarray
    action_std: np.ndarray

    @classmethod
    def from_data(cls, states: np.ndarray, actions: np.ndarray) -> Normalization:
        """Stats of (N, 28) states and actions; stds are floored at :data:`STD_FLOOR`."""
        return cls(
            states.mean(0), np.maximum(states.std(0), STD_FLOOR), actions.mean(0), np.maximum(actions.std(0), STD_FLOOR)
        )

    def to_json(self) -> dict:
        return {"schema": NORMALIZATION_SCHEMA, **{k: np.asarray(v, float).tolist() for k, v in asdict(self).items()}}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Normalization:
        if data.get("schema") != NORMALIZATION_SCHEMA:
            raise InputError(f"not a {NORMALIZATION_SCHEMA} file")
        names = ("state_mean", "state_std", "action_mean", "action_std")
        arrays = {k: np.asarray(data[k], dtype=np.float64) for k in names}
        for name, values in arrays.items():
            if values.shape != (DOF,) or not np.all(np.isfinite(values)):
                raise InputError(f"normalization {name}: expected {DOF} finite numbers")
        return cls(**arrays)


def encode_instructions(config: BuiltinConfig, instructions: Sequence[str]) -> torch.Tensor:
    """int64 (K, L) word ids (:meth:`BuiltinConfig.token_ids`) of ``instructions``, right-padded with 0 (L = the
    longest)."""
    ids = [config.token_ids(text) for text in instructions]
    out = torch.zeros(len(ids), max(map(len, ids), default=1), dtype=torch.int64)
    for row, values in enumerate(ids):
        out[row, : len(values)] = torch.tensor(values)
    return out


def resize_images(images: torch.Tensor, size: int) -> torch.Tensor:
    """uint8 (B, H, W, 3) → uint8 (B, size, size, 3): antialiased bilinear resize, rounded (identity if equal).

    The trainer resizes dataset frames with this function and the policy resizes observations with it, so a
    checkpoint sees the same pixels whichever size the images were rendered at.
    """
    if images.shape[1] == size and images.shape[2] == size:
        return images
    x = images.permute(0, 3, 1, 2).float()
    x = F.interpolate(x, size=(size, size), mode="bilinear", antialias=True, align_corners=False)
    return x.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1)


class CameraEncoder(nn.Module):
    """uint8 (B, S, S, 3) image → float (B, visual_dim) visual feature."""

    def __init__(self, image_size: int, channels: Sequence[int], visual_dim: int, activation: str) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = 3
        for out in channels:
            conv = nn.Conv2d(width, out, 3, stride=2, padding=1)
            layers += [conv, nn.GroupNorm(8, out), CNN_ACTIVATIONS[activation]()]
            width = out
        self.conv = nn.Sequential(*layers)
        side = image_size // 2 ** len(channels)
        self.project = nn.Sequential(nn.Flatten(), nn.Linear(width * side * side, visual_dim), nn.LayerNorm(visual_dim))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = images.permute(0, 3, 1, 2).float() / 255.0 - 0.5  # channels-last strides, from the NHWC image
        if torch.is_autocast_enabled("cpu"):
            # bf16 training: GroupNorm's CPU backward on channels-last bf16 activations took 2.4 ms a call, 39 % of
            # a W step; contiguous NCHW trains 1.27× faster. fp32 (inference, fp32 training) keeps the strides:
            # there NCHW made oneDNN's convolutions reorder at every call and was no faster.
            x = x.contiguous()
        return self.project(self.conv(x))


@dataclass
class ModelOutput:
    """One forward pass: ``visual`` (B, cameras × visual_dim), ``token`` (B, d), ``chunk`` (B, chunk, 28)
    normalized actions."""

    visual: torch.Tensor
    token: torch.Tensor
    chunk: torch.Tensor


class BuiltinModel(nn.Module):
    """The network of the module docstring; works on normalized state and actions."""

    def __init__(self, config: BuiltinConfig) -> None:
        super().__init__()
        self.config = config
        d = config.token_dim
        self.encoders = nn.ModuleDict(
            {c: CameraEncoder(config.image_size, config.channels, config.visual_dim, config.activation)
             for c in config.cameras}
        )
        self.visual_tokens = nn.ModuleDict({c: nn.Linear(config.visual_dim, d) for c in config.cameras})
        self.state_token = nn.Sequential(nn.Linear(DOF, d), nn.GELU(), nn.Linear(d, d))
        self.readout = nn.Parameter(torch.zeros(1, 1, d))
        if config.task_conditioned:
            self.task_embedding = nn.Embedding(len(config.vocabulary) + 1, d, padding_idx=0)
        tokens = 2 + int(config.task_conditioned) + len(config.cameras)
        self.type_embedding = nn.Parameter(torch.randn(1, tokens, d) * 0.02)
        layer = nn.TransformerEncoderLayer(
            d, config.heads, dim_feedforward=4 * d, dropout=0.0, activation="gelu", batch_first=True, norm_first=True
        )
        self.fusion = nn.TransformerEncoder(layer, config.layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d)
        self.head = nn.Sequential(nn.Linear(d, 2 * d), nn.GELU(), nn.Linear(2 * d, config.chunk * DOF))

    def forward(
        self, images: Mapping[str, torch.Tensor], state: torch.Tensor, task: torch.Tensor | None = None
    ) -> ModelOutput:
        """``images``: camera → uint8 (B, S, S, 3); ``state``: normalized (B, 28); ``task``: int64 (B, L) word
        ids (:func:`encode_instructions`), required by a task-conditioned model and ignored otherwise."""
        features = [self.encoders[c](images[c]) for c in self.config.cameras]
        tokens = [self.readout.expand(len(state), -1, -1), self.state_token(state)[:, None]]
        if self.config.task_conditioned:
            if task is None:
                raise ValueError("this model is task-conditioned: pass the instruction's word ids")
            words = (task > 0).unsqueeze(-1)
            summed = (self.task_embedding(task) * words).sum(1)
            tokens.append((summed / words.sum(1).clamp(min=1))[:, None])
        tokens += [self.visual_tokens[c](f)[:, None] for c, f in zip(self.config.cameras, features)]
        fused = self.norm(self.fusion(torch.cat(tokens, dim=1) + self.type_embedding)[:, 0])
        chunk = self.head(fused).view(-1, self.config.chunk, DOF)
        return ModelOutput(visual=torch.cat(features, dim=1), token=fused, chunk=chunk)


def save_checkpoint(
    directory: str | Path, model: BuiltinModel, normalization: Normalization, mixture: Mapping[str, Any]
) -> Path:
    """Write weights, config, normalization and mixture into ``directory`` (each file atomically replaced)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    weights = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    with fileio.atomic_path(directory / WEIGHTS_FILE) as tmp:
        save_file(weights, str(tmp))
    for name, data in (
        (CONFIG_FILE, model.config.to_json()),
        (NORMALIZATION_FILE, normalization.to_json()),
        (MIXTURE_FILE, dict(mixture)),
    ):
        fileio.write_json(directory / name, data)
    return directory


def load_checkpoint(directory: str | Path) -> tuple[BuiltinModel, Normalization, dict]:
    """The model (eval mode, CPU), its normalization and the mixture it was trained on.

    Raises ``FileNotFoundError``/``ValueError`` naming the missing or bad file.
    """
    directory = Path(directory)
    for name in (CONFIG_FILE, WEIGHTS_FILE, NORMALIZATION_FILE, MIXTURE_FILE):
        if not (directory / name).is_file():
            raise FileNotFoundError(f"{directory / name}: missing; not a built-in policy checkpoint")
    try:
        config = BuiltinConfig.from_json(json.loads((directory / CONFIG_FILE).read_text()))
        normalization = Normalization.from_json(json.loads((directory / NORMALIZATION_FILE).read_text()))
        mixture = json.loads((directory / MIXTURE_FILE).read_text())
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{directory}: bad checkpoint file ({exc})") from None
    model = BuiltinModel(config)
    try:
        model.load_state_dict(load_file(str(directory / WEIGHTS_FILE)))
    except RuntimeError as exc:
        raise InputError(f"{directory / WEIGHTS_FILE}: weights do not match {CONFIG_FILE} ({exc})") from None
    return model.eval(), normalization, mixture


@dataclass
class BuiltinPolicy:
    """A checkpoint as a :class:`~handprior.policies.base.RepresentationPolicy`.

    ``act(obs)`` returns ``(steps_per_query, 28)`` absolute joint targets (radians): the first rows of the
    predicted chunk, averaged with the previous query's overlapping rows when the checkpoint enables temporal
    ensembling. ``representations(obs)`` returns float32 arrays of fixed shapes and leaves the policy's state alone:

    ``visual``        (len(cameras) × visual_dim,)  per-camera visual features, in ``config.cameras`` order
    ``token``         (token_dim,)                  the fused token
    ``action``        (chunk × 28,)                 the predicted chunk of absolute targets, row-major
    ``action_delta``  (chunk × 28,)                 the chunk minus the current state ``agent_pos``, row-major

    Observation images of cameras outside ``config.cameras`` are ignored; a missing wrist image is zero-filled
    for a checkpoint trained with zero-filled wrists (``zero_wrist_ok``) and an error otherwise.
    """

    model: BuiltinModel
    normalization: Normalization
    mixture: dict = field(default_factory=dict)
    _previous: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        n = self.normalization
        self._stats = {k: torch.as_tensor(getattr(n, k), dtype=torch.float32) for k in asdict(n)}
        self._encoded: dict[str, torch.Tensor] = {}

    @classmethod
    def load(cls, directory: str | Path, steps_per_query: int | None = None) -> BuiltinPolicy:
        """The policy of a checkpoint directory; ``steps_per_query`` overrides the checkpoint's (rows per ``act``)."""
        model, normalization, mixture = load_checkpoint(directory)
        if steps_per_query is not None and steps_per_query != model.config.steps_per_query:
            model.config = replace(model.config, steps_per_query=int(steps_per_query))
        return cls(model, normalization, mixture)

    @classmethod
    def from_spec(cls, spec, **context: Any) -> BuiltinPolicy:
        """Build from a ``builtin:CKPT_DIR`` spec inside an evaluation worker, with one torch thread (DESIGN's
        workers run single-threaded). ``context["chunk"]``, the run's steps per query, if given, sets how many rows
        ``act`` returns.

        The instances of one checkpoint in a process (a worker's slots, ``eval --envs-per-worker``) share one
        loaded model: inference never changes it, and each instance keeps its own episode state.

        No batch method (``act_batch``): batched forward passes differ from single ones in the last float bits
        (oneDNN picks one convolution kernel for a batch of 1 and another for more; MKL's matmul kernels change
        at 2 and 8 rows; measured up to 1.7e-6 rad in the chunk), and an episode must not depend on its
        companions in the worker. :meth:`representations_many` batches within an episode instead."""
        torch.set_num_threads(1)
        return cls(*_loaded(spec.target, context.get("chunk")))

    @property
    def config(self) -> BuiltinConfig:
        return self.model.config

    @property
    def cameras(self) -> tuple[str, ...]:
        """Cameras this checkpoint uses (the runner needs to render only these)."""
        return self.config.cameras

    @property
    def image_size(self) -> tuple[int, int]:
        """(height, width) the CNNs see; rendering at this size avoids a resize."""
        return (self.config.image_size, self.config.image_size)

    @property
    def steps_per_query(self) -> int:
        return self.config.steps_per_query

    def reset(self) -> None:
        self._previous = None

    def act(self, observation: Mapping[str, Any]) -> np.ndarray:
        chunk = self._infer([observation])[2][0]
        k = self.config.steps_per_query
        executed = chunk[:k]
        if self.config.temporal_ensemble and self._previous is not None:
            executed = 0.5 * (executed + self._previous[k : 2 * k])
        self._previous = chunk
        return executed.astype(np.float64)

    def representations(self, observation: Mapping[str, Any]) -> dict[str, np.ndarray]:
        return self.representations_many([observation])[0]

    def representations_many(self, observations: Sequence[Mapping[str, Any]]) -> list[dict[str, np.ndarray]]:
        """:meth:`representations` of several observations in one forward pass (the runner passes an observation
        and its wrist-masked copies: 3–4× cheaper than one pass each). A row of a batched pass may differ from a
        single pass in the last float bits; the runner always passes the same number of observations, so the
        values do not depend on anything but the observations."""
        visual, token, chunk = self._infer(observations)
        return [
            {
                "visual": visual[i],
                "token": token[i],
                "action": chunk[i].reshape(-1),
                "action_delta": (chunk[i] - np.asarray(obs["agent_pos"], dtype=np.float32)).reshape(-1),
            }
            for i, obs in enumerate(observations)
        ]

    def _infer(self, observations: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(visual (B, ·), token (B, d), absolute chunks (B, chunk, 28)) as float32 numpy arrays, one forward pass
        over the B observations."""
        state = torch.as_tensor(np.stack([np.asarray(o["agent_pos"], dtype=np.float32).reshape(DOF)
                                          for o in observations]))
        images = self._images([o.get("pixels") or {} for o in observations])
        task = self._task(observations)
        with torch.inference_mode():
            out = self.model(images, (state - self._stats["state_mean"]) / self._stats["state_std"], task)
            chunk = out.chunk * self._stats["action_std"] + self._stats["action_mean"]
        return out.visual.numpy(), out.token.numpy(), chunk.numpy()

    def _task(self, observations: Sequence[Mapping[str, Any]]) -> torch.Tensor | None:
        """Word ids (B, L) of the observations' instructions for a task-conditioned checkpoint, else ``None``."""
        if not self.config.task_conditioned:
            return None
        rows = []
        for observation in observations:
            instruction = observation.get(OBSERVATION_TASK)
            if not isinstance(instruction, str):
                raise ValueError(
                    f"this checkpoint is task-conditioned: the observation needs {OBSERVATION_TASK!r} (the "
                    f"instruction text; known: {'; '.join(self.config.instructions)}), got {instruction!r}"
                )
            if instruction not in self._encoded:
                self._encoded[instruction] = encode_instructions(self.config, [instruction])
            rows.append(self._encoded[instruction])
        width = max(r.shape[1] for r in rows)
        return torch.cat([F.pad(r, (0, width - r.shape[1])) for r in rows])

    def _images(self, pixels: Sequence[Mapping[str, np.ndarray]]) -> dict[str, torch.Tensor]:
        """camera → uint8 (B, S, S, 3) of the B observations' ``pixels``, resized to the checkpoint's size."""
        size = self.config.image_size
        images = {}
        for camera in self.config.cameras:
            stack = []
            for frames in pixels:
                image = frames.get(camera)
                if image is None:
                    if camera == HIGH_CAMERA or not self.config.zero_wrist_ok:
                        raise ValueError(
                            f"the observation lacks camera {camera!r}, which this checkpoint uses "
                            f"(cameras {', '.join(self.config.cameras)}); got {', '.join(frames) or 'none'}"
                        )
                    stack.append(torch.zeros(1, size, size, 3, dtype=torch.uint8))
                    continue
                image = np.asarray(image)
                if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
                    raise ValueError(f"camera {camera!r}: expected uint8 (H, W, 3), got {image.dtype} {image.shape}")
                stack.append(resize_images(torch.from_numpy(np.ascontiguousarray(image))[None], size))
            images[camera] = torch.cat(stack)
        return images


_LOADED: dict[tuple, tuple[BuiltinModel, Normalization, dict]] = {}
"""Checkpoints loaded in this process, by (directory, weights file's mtime, steps per query)."""


def _loaded(directory: str | Path, steps_per_query: int | None) -> tuple[BuiltinModel, Normalization, dict]:
    """The model, normalization and mixture of a checkpoint, loaded once per process (reloaded when its
    weights file changes); ``steps_per_query`` as in :meth:`BuiltinPolicy.load`."""
    path = Path(directory).resolve()
    weights = path / WEIGHTS_FILE
    key = (str(path), weights.stat().st_mtime_ns if weights.is_file() else None, steps_per_query)
    if key not in _LOADED:
        policy = BuiltinPolicy.load(path, steps_per_query=steps_per_query)
        _LOADED[key] = (policy.model, policy.normalization, policy.mixture)
    return _LOADED[key]

