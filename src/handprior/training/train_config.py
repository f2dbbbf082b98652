"""One training run's settings (:class:`TrainConfig`): the only home of ``handprior train``'s defaults.

Torch-free, like the :class:`~handprior.policies.builtin_config.BuiltinConfig` it nests, so that the CLI takes its
option defaults from here without loading torch at start-up; :mod:`handprior.training.trainer` runs the loop.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Sequence

from handprior.data.mixture import DatasetEntry
from handprior.errors import InputError
from handprior.numerics import Precision, PrecisionChoice, choose_precision
from handprior.policies.builtin_config import BuiltinConfig, vocabulary_of
from handprior.vocabulary import CAMERAS, HIGH_CAMERA

MEMBER_PREFIX = "seed"
"""A member's checkpoint directory is ``OUT/seed<s>``."""
DATA_DECIDES = ("cameras", "zero_wrist_ok", "vocabulary", "instructions")
"""Fields of a checkpoint's :class:`BuiltinConfig` that the datasets decide (:meth:`TrainConfig.model_config`),
not :attr:`TrainConfig.policy`."""
RESUMABLE_SETTINGS = ("steps", "checkpoint_every", "threads", "device", "out")
"""Settings that may differ between an interrupted run and its resumption (all others must match). A larger
``steps`` continues a finished run; the cosine schedule is then that of the new total from the current step on.
``out`` is where the checkpoint is now: the same directory spelled otherwise, or moved, is the same run."""
SETTINGS_BEFORE_THEY_EXISTED = {
    "precision": "fp32", "activation": "gelu", "seeds": 1,
    # TrainConfig gave no way to change these before it nested the policy's config: they were BuiltinConfig's
    "channels": (32, 64, 128, 128), "visual_dim": 128, "token_dim": 128, "layers": 2, "heads": 4,
}
"""What a training state saved before a setting existed ran with (such runs resume only with that value)."""


def member_out(out: Path, seed: int) -> Path:
    """The checkpoint directory of the member with ``seed`` in the ensemble run ``out``."""
    return Path(out) / f"{MEMBER_PREFIX}{seed}"


def model_cameras(entries: Sequence[DatasetEntry]) -> tuple[str, ...]:
    """Cameras a model trained on ``entries`` encodes: the head camera alone if every entry is H, else all three
    (an H entry in such a mixture gets zero wrist images, like Z)."""
    if all(e.camera_format == "H" for e in entries):
        return (HIGH_CAMERA,)
    return CAMERAS


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        datasets: the parsed ``--dataset`` entries (the first is the target task).
        out: the checkpoint directory.
        sim_ratio: α of the mixture, or ``None`` for the natural ratio.
        steps: optimizer steps in total (a resumed run continues up to this).
        batch_size: samples per step.
        lr: peak learning rate.
        policy: the checkpoint's architecture and inference settings (image size, chunk, steps per query,
            temporal ensembling, activation, layer sizes); its :data:`DATA_DECIDES` fields stay at their defaults,
            the datasets decide them.
        shift: random-shift augmentation, ± pixels.
        seed: seeds weights, sampler and augmentation.
        seeds: K, training seeds ``seed … seed + K − 1`` trained together (:meth:`members`); 1 is one run.
        checkpoint_every: steps between checkpoints.
        threads: workers, each computing the gradient of 1/threads of the batch with one torch thread
            (:class:`~handprior.training.step.ShardedStep`); ``None``: one per CPU core.
        device: ``cpu`` or ``cuda``.
        precision: ``fp32`` or ``bf16`` (autocast forward pass); ``None``: :func:`~handprior.numerics.choose_precision`
            decides (``$HANDPRIOR_PRECISION``, else bf16 exactly where the CPU has native bfloat16).
        configuration: the Table II configuration the datasets come from (:mod:`handprior.training.configs`),
            recorded in ``mixture.json``; ``None`` for a mixture given dataset by dataset.
    """

    datasets: tuple[DatasetEntry, ...]
    out: Path
    sim_ratio: float | None = None
    steps: int = 4000
    batch_size: int = 64
    lr: float = 5e-4
    policy: BuiltinConfig = field(default_factory=BuiltinConfig)
    shift: int = 2
    seed: int = 0
    seeds: int = 1
    checkpoint_every: int = 500
    threads: int | None = None
    device: str = "cpu"
    precision: Precision | None = None
    configuration: str | None = None

    def __post_init__(self) -> None:
        if self.device not in ("cpu", "cuda"):
            raise InputError(f"--device {self.device!r}: use cpu or cuda")
        self.precision_choice()  # validates --precision and $HANDPRIOR_PRECISION
        if self.sim_ratio is not None and not 0 <= self.sim_ratio <= 1:
            raise InputError(f"--sim-ratio {self.sim_ratio}: must lie in [0, 1]")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise InputError(f"--lr {self.lr}: the learning rate must be a positive number")
        if self.seeds < 1:
            raise InputError(f"--seeds {self.seeds}: must be ≥ 1")
        if self.threads is not None and self.threads < 1:
            raise InputError(f"--threads {self.threads}: must be ≥ 1")
        default = BuiltinConfig()
        for name in DATA_DECIDES:
            if getattr(self.policy, name) != getattr(default, name):
                raise InputError(f"TrainConfig.policy.{name}: the datasets decide it; leave it at its default "
                                 f"{getattr(default, name)!r}")
        self.model_config()  # validates the policy's settings with the datasets' cameras before any data is loaded

    def model_config(self, instructions: Sequence[str] = ()) -> BuiltinConfig:
        """The checkpoint's architecture and inference settings for this run: :attr:`policy` with the datasets'
        cameras; ``instructions`` (the mixture's, :func:`~handprior.training.data.mixture_instructions`) make it
        task-conditioned if there are two or more."""
        cameras = model_cameras(self.datasets)
        conditioned = tuple(instructions) if len(set(instructions)) > 1 else ()
        return replace(
            self.policy,
            cameras=cameras,
            zero_wrist_ok=len(cameras) > 1 and any(e.camera_format != "W" for e in self.datasets),
            vocabulary=vocabulary_of(conditioned),
            instructions=conditioned,
        )

    def precision_choice(self) -> PrecisionChoice:
        """The precision this run trains at, and why (:func:`~handprior.numerics.choose_precision`)."""
        return choose_precision(self.precision, self.device)

    def settings(self) -> dict:
        """JSON-ready settings (saved in the training state, compared on resume: a run resumes at the precision
        it began with). One flat name per setting, the policy's among them, as before :attr:`policy` was nested:
        a state saved then reads the same."""
        data = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "policy"}
        data.update((k, v) for k, v in asdict(self.policy).items() if k not in DATA_DECIDES)
        data["precision"] = self.precision_choice().precision
        data["datasets"] = [f"{e.path.resolve()}:{e.camera_format}" for e in self.datasets]
        data["out"] = str(self.out)
        return data

    def members(self) -> tuple[TrainConfig, ...]:
        """The single runs this run trains: itself, or with ``seeds`` > 1 one per seed ``s`` into
        ``out/seed<s>`` (:func:`member_out`), each the run ``--seed s`` would be."""
        if self.seeds == 1:
            return (self,)
        return tuple(replace(self, seed=s, seeds=1, out=member_out(self.out, s))
                     for s in range(self.seed, self.seed + self.seeds))

    @property
    def workers(self) -> int:
        """Gradient workers: ``threads``, else one per CPU core (one on CUDA)."""
        if self.device == "cuda":
            return 1
        return self.threads if self.threads is not None else max(1, os.cpu_count() or 1)
