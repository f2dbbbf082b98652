"""The built-in policy's architecture and inference settings (:class:`BuiltinConfig`, a checkpoint's
``config.json``) and its instruction tokenizer: the only home of their defaults.

Torch-free, so that ``handprior train``'s options take their defaults from here (and ``TrainConfig`` nests a
``BuiltinConfig``) without loading torch at start-up; the network itself is :mod:`handprior.policies.builtin`.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from typing import Any, Mapping, Sequence

from handprior import STEPS_PER_QUERY
from handprior.errors import InputError
from handprior.vocabulary import CAMERAS, HIGH_CAMERA

CONFIG_SCHEMA = "handprior.builtin_policy/1"
ACTIVATIONS = ("relu", "gelu")
"""Names of the CNNs' nonlinearity (:attr:`BuiltinConfig.activation`)."""


@dataclass(frozen=True)
class BuiltinConfig:
    """Architecture and inference settings of one checkpoint (``config.json``).

    Attributes:
        cameras: camera names the model encodes, in order: ``("cam_high",)`` for an H-format mixture, the head
            and both wrist cameras otherwise.
        zero_wrist_ok: whether the training mixture fed all-zero wrist images (a Z-format dataset); such a
            checkpoint substitutes zeros for wrist images an observation lacks. A pure W checkpoint requires them.
        image_size: side S of the square images the CNNs see, pixels; other sizes are resized.
        chunk: action rows predicted per query.
        steps_per_query: rows of each chunk executed before the next query (``act`` returns that many rows).
        temporal_ensemble: average the executed rows with the overlapping rows of the previous query's chunk
            (needs ``chunk ≥ 2 × steps_per_query``).
        channels: output channels of the four stride-2 convolutions of each camera's CNN.
        activation: the CNNs' nonlinearity, ``relu`` (the recipe) or ``gelu`` (checkpoints written before
            ``activation`` existed). GELU's erf and its backward pass were 18 % of a training step on a CPU;
            ReLU costs a fraction of that.
        visual_dim: size of each camera's visual feature.
        token_dim: size d of every token and of the fused token.
        layers, heads: of the fusion transformer.
        vocabulary: the words of the training instructions (:func:`tokenize_instruction`), sorted; empty for a
            checkpoint that is not task-conditioned (trained on one instruction, or written before
            conditioning existed), which ignores the observation's ``task``.
        instructions: the training instructions, for error messages and the report.
    """

    cameras: tuple[str, ...] = (HIGH_CAMERA,)
    zero_wrist_ok: bool = False
    image_size: int = 64
    chunk: int = 16
    steps_per_query: int = STEPS_PER_QUERY
    temporal_ensemble: bool = False
    channels: tuple[int, ...] = (32, 64, 128, 128)
    activation: str = "relu"
    visual_dim: int = 128
    token_dim: int = 128
    layers: int = 2
    heads: int = 4
    vocabulary: tuple[str, ...] = ()
    instructions: tuple[str, ...] = ()

    @property
    def task_conditioned(self) -> bool:
        return bool(self.vocabulary)

    def __post_init__(self) -> None:
        known = CAMERAS
        if not self.cameras or any(c not in known for c in self.cameras):
            raise InputError(f"cameras {self.cameras}: choose from {known}")
        if self.image_size % 16:
            raise InputError(f"image_size {self.image_size}: must be a multiple of 16 (four stride-2 convolutions)")
        if not 1 <= self.steps_per_query <= self.chunk:
            raise InputError(f"steps_per_query {self.steps_per_query} must lie in 1..chunk ({self.chunk})")
        if self.temporal_ensemble and self.chunk < 2 * self.steps_per_query:
            raise InputError(
                f"temporal_ensemble needs chunk ≥ 2 × steps_per_query, got {self.chunk}, {self.steps_per_query}"
            )
        if self.activation not in ACTIVATIONS:
            raise InputError(f"activation {self.activation!r}: use one of {', '.join(ACTIVATIONS)}")
        if list(self.vocabulary) != sorted(set(self.vocabulary)):
            raise InputError("vocabulary must be sorted words without repeats")
        for instruction in self.instructions:
            self.token_ids(instruction)

    def token_ids(self, instruction: str) -> list[int]:
        """Ids (1-based; 0 pads) of the instruction's words in :attr:`vocabulary`.

        Raises ``ValueError`` naming the unknown words and the instructions this checkpoint was trained on."""
        words = tokenize_instruction(instruction)
        index = {w: i + 1 for i, w in enumerate(self.vocabulary)}
        unknown = [w for w in words if w not in index]
        if unknown or not words:
            raise InputError(
                f"instruction {instruction!r}: " + (f"unknown word(s) {', '.join(unknown)}" if unknown else "no words")
                + f"; this checkpoint knows the instructions: {'; '.join(self.instructions)}"
            )
        return [index[w] for w in words]

    def to_json(self) -> dict:
        return {"schema": CONFIG_SCHEMA, **asdict(self)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> BuiltinConfig:
        data = dict(data)
        if data.pop("schema", None) != CONFIG_SCHEMA:
            raise InputError(f"not a {CONFIG_SCHEMA} config")
        for name in ("cameras", "channels", "vocabulary", "instructions"):
            if name in data:
                data[name] = tuple(data[name])
        data.setdefault("activation", "gelu")  # the CNNs' nonlinearity before the field existed
        return cls(**data)


def tokenize_instruction(instruction: str) -> tuple[str, ...]:
    """The deterministic tokenizer of task-conditioned checkpoints: lower-case runs of letters and digits
    (``"Pick the apple, place it on the plate."`` → ``pick the apple place it on the plate``)."""
    return tuple(re.findall(r"[a-z0-9]+", str(instruction).lower()))


def vocabulary_of(instructions: Sequence[str]) -> tuple[str, ...]:
    """The sorted words of ``instructions`` (a checkpoint's :attr:`BuiltinConfig.vocabulary`)."""
    return tuple(sorted({w for text in instructions for w in tokenize_instruction(text)}))
