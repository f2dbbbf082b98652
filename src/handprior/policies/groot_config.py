"""How to reach a GR00T inference server: its address, request layout, camera names, token, timeout and frame
encoding (:class:`GrootConfig`, parsed from a ``groot:`` policy spec); the client is :mod:`handprior.policies.groot`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, Mapping

from handprior.errors import InputError
from handprior.policies.groot_wire import ARRAY_ENCODINGS, JPEG_QUALITY_RANGE
from handprior.vocabulary import CAMERAS

if TYPE_CHECKING:
    from handprior.policies.registry import PolicySpec

Layout = Literal["n1.5", "n1.5-obs", "n1.6", "n1.6-sim"]
LAYOUTS: tuple[Layout, ...] = ("n1.5", "n1.5-obs", "n1.6", "n1.6-sim")
"""The request layouts, in the order ``auto`` tries them when nothing else tells."""
AUTO = "auto"
LAYOUT_SPELLINGS: Mapping[str, Layout] = {"n15": "n1.5", "n15-obs": "n1.5-obs", "n16": "n1.6", "n16-sim": "n1.6-sim"}
"""Short spellings of the ``layout`` option, for the layouts of the same meaning."""

DEFAULT_CAMERAS: Mapping[str, str] = {camera: camera for camera in CAMERAS}
"""handprior camera → server camera: by default every camera under its own name (``video.cam_high``, ...)."""

DEFAULT_TIMEOUT_S = 15.0
"""Seconds to wait for each send and each reply; GR00T's own client waits as long."""

DEFAULT_LANGUAGE_KEY = "annotation.human.task_description"
"""Where the task instruction goes when the server's modality config does not say."""


@dataclass(frozen=True)
class GrootConfig:
    """Where the server is and how to talk to it.

    Attributes:
        address: ``tcp://HOST:PORT`` of the server's REP socket.
        layout: a request layout of :data:`LAYOUTS`, or ``"auto"`` to detect it from the server's replies.
        cameras: the complete camera mapping, handprior camera → server camera name (without ``video.``);
            cameras not listed are never sent.
        api_token: the token the server checks, or ``None``.
        timeout_s: seconds to wait for each send and for each reply before :class:`PolicyTimeout`.
        jpeg_quality: send each video frame as JPEG bytes of this libjpeg quality (1–100) instead of a raw
            array, as GR00T's N1.5 robot client does (``n1.5-obs`` servers decode them); ``None``: raw arrays.
        array_encoding: how request arrays travel (:data:`~handprior.policies.groot_wire.ARRAY_ENCODINGS`);
            ``None``: as the server's modality config shows (``npy`` when it offers none).
    """

    address: str
    layout: Layout | Literal["auto"] = AUTO
    cameras: Mapping[str, str] = field(default_factory=lambda: dict(DEFAULT_CAMERAS))
    api_token: str | None = None
    timeout_s: float = DEFAULT_TIMEOUT_S
    jpeg_quality: int | None = None
    array_encoding: str | None = None

    def __post_init__(self) -> None:
        if self.array_encoding not in (None, *ARRAY_ENCODINGS):
            raise InputError(f"arrays must be one of {', '.join(ARRAY_ENCODINGS)}, got {self.array_encoding!r}")
        object.__setattr__(self, "layout", LAYOUT_SPELLINGS.get(self.layout, self.layout))
        if self.layout not in (AUTO, *LAYOUTS):
            spellings = ", ".join((AUTO, *LAYOUTS, *LAYOUT_SPELLINGS))
            raise InputError(f"layout must be one of {spellings}, got {self.layout!r}")
        if not 0 < self.timeout_s < float("inf"):  # nan and inf too: zmq needs finite milliseconds
            raise InputError(f"timeout must be a positive number of seconds, got {self.timeout_s!r}")
        if self.jpeg_quality is not None:
            low, high = JPEG_QUALITY_RANGE
            if not low <= self.jpeg_quality <= high:
                raise InputError(f"jpeg quality must be {low}..{high}, got {self.jpeg_quality}")
            if self.layout not in (AUTO, "n1.5-obs"):
                raise InputError(f"jpeg frames are decoded only by n1.5-obs servers, not by layout {self.layout}")
        if not self.cameras:
            raise InputError("the camera mapping is empty")
        for source, target in self.cameras.items():
            if source not in CAMERAS:
                known = ", ".join(CAMERAS)
                raise InputError(f"unknown camera {source!r} in the camera mapping (cameras: {known})")
            if not target or any(c.isspace() or c in ",=" for c in target):
                raise InputError(f"bad server camera name {target!r} for {source}")
        targets = list(self.cameras.values())
        if len(set(targets)) != len(targets):
            raise InputError(f"two cameras map to the same server camera: {dict(self.cameras)}")
        if self.api_token == "":
            raise InputError("the API token is empty")

    @classmethod
    def from_spec(cls, spec: PolicySpec) -> GrootConfig:
        """The configuration a ``groot:`` spec describes (options as in :mod:`handprior.policies.registry`).

        Raises ``ValueError`` for a bad option value, or when ``token_env`` names an unset variable.
        """
        options = spec.options
        kwargs: dict[str, Any] = {"address": spec.target}
        if "layout" in options:
            kwargs["layout"] = options["layout"]
        if "cameras" in options:
            kwargs["cameras"] = parse_camera_mapping(options["cameras"])
        if "jpeg" in options:
            try:
                kwargs["jpeg_quality"] = int(options["jpeg"])
            except ValueError:
                raise InputError(f"jpeg must be a quality 1..100, got {options['jpeg']!r}") from None
        if "arrays" in options:
            kwargs["array_encoding"] = options["arrays"]
        if "timeout" in options:
            try:
                kwargs["timeout_s"] = float(options["timeout"])
            except ValueError:
                raise InputError(f"timeout must be seconds, got {options['timeout']!r}") from None
        if "token" in options and "token_env" in options:
            raise InputError("give token or token_env, not both")
        if "token" in options:
            kwargs["api_token"] = options["token"]
        if "token_env" in options:
            variable = options["token_env"]
            if variable not in os.environ:
                raise InputError(f"token_env: environment variable {variable!r} is not set")
            kwargs["api_token"] = os.environ[variable]
        return cls(**kwargs)


def parse_camera_mapping(text: str) -> dict[str, str]:
    """Parse ``cam_high=rs_view,cam_left_wrist=left_wrist`` (a leading ``video.`` on a target is dropped)."""
    mapping: dict[str, str] = {}
    for pair in text.split(","):
        source, sep, target = (part.strip() for part in pair.partition("="))
        if not sep or not source or not target:
            raise InputError(f"camera mapping {pair!r} is not HANDPRIOR_CAMERA=SERVER_CAMERA")
        if source in mapping:
            raise InputError(f"camera {source!r} mapped twice")
        mapping[source] = target.removeprefix("video.")
    return mapping
