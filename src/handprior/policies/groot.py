"""A client of a GR00T inference server: the policy runs remotely, this adapter speaks its wire protocol.

Transport: ZMQ REQ/REP over TCP. Each request is a msgpack map ``{"endpoint": ..., "data": ...,
"api_token"?: ...}``; ndarrays travel as ``{"__ndarray_class__": True, "as_npy": <np.save bytes>}`` and are
loaded with ``allow_pickle=False``. Nothing received is ever unpickled: a pickled reply (e.g. from a server
that still uses a torch/pickle serializer) or an array that needs pickle is refused with
:class:`~handprior.policies.errors.PolicyProtocolError`.

Two observation layouts (state in radians, DESIGN order, split by :func:`~handprior.embodiment.group_slice`):

``n1.5`` (default), flat keys, ``get_action`` data is the observation itself::

    {"video.<cam>": uint8 (1, H, W, 3), "state.left_arm": float32 (1, 7), ..., "state.right_hand": (1, 7),
     "annotation.human.task_description": [task]}
    reply: {"action.left_arm": (k, 7), ..., "action.right_hand": (k, 7)}

``n1.6`` (N1.6 and later), nested modalities with a batch axis B = 1, ``get_action`` data is
``{"observation": ..., "options": None}``::

    {"video": {cam: uint8 (1, 1, H, W, 3)}, "state": {"left_arm": float32 (1, 1, 7), ...},
     "language": {"annotation.human.task_description": [[task]]}}
    reply: [action, info] with action {"left_arm": (1, k, 7), ...}

Both replies are joined into one ``(k, 28)`` float64 chunk of absolute joint targets in DESIGN order. When the
server offers ``get_modality_config``, its declared video, state, action and language keys decide what is
sent and checked, so a mismatch is reported before any inference.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, Mapping

import msgpack
import numpy as np
import zmq

from handprior.embodiment import DOF, group_slice
from handprior.policies.base import Observation
from handprior.policies.errors import PolicyConnectionLost, PolicyProtocolError, PolicyTimeout

if TYPE_CHECKING:
    from handprior.policies.registry import PolicySpec

Layout = Literal["n1.5", "n1.6"]
LAYOUTS: tuple[Layout, ...] = ("n1.5", "n1.6")

HANDPRIOR_CAMERAS = ("cam_high", "cam_left_wrist", "cam_right_wrist")
"""Camera names of handprior observations (``observation["pixels"]``)."""

DEFAULT_CAMERAS: Mapping[str, str] = {camera: camera for camera in HANDPRIOR_CAMERAS}
"""handprior camera → server camera: by default every camera under its own name (``video.cam_high``, ...)."""

DEFAULT_TIMEOUT_S = 15.0
"""Seconds to wait for each send and each reply; GR00T's own client waits as long."""

DEFAULT_LANGUAGE_KEY = "annotation.human.task_description"
"""Where the task instruction goes when the server's modality config does not say."""

GROOT_GROUPS: dict[str, slice] = {
    "left_arm": group_slice("left", "arm"),
    "right_arm": group_slice("right", "arm"),
    "left_hand": group_slice("left", "hand"),
    "right_hand": group_slice("right", "hand"),
}
"""GR00T's G1 state/action group names and their slices of the 28-D vector (7 joints each)."""

_GROUP_WIDTH = 7


@dataclass(frozen=True)
class ModalityConfig:
    """One modality of a server's ``get_modality_config`` reply.

    Attributes:
        delta_indices: time offsets (dataset frames) the modality spans; ``(0,)`` is the current frame only,
            and for ``action`` its length is the chunk horizon.
        modality_keys: the keys of the modality, as the server names them (``video.rs_view`` in N1.5,
            ``rs_view`` in N1.6).
        fields: every field the server sent, as decoded JSON (hashed into the provenance).
    """

    delta_indices: tuple[int, ...]
    modality_keys: tuple[str, ...]
    fields: Mapping[str, Any]

    def bare_keys(self, prefix: str) -> tuple[str, ...]:
        """``modality_keys`` without N1.5's ``"<prefix>."`` prefix, so both layouts compare alike."""
        return tuple(key.removeprefix(prefix + ".") for key in self.modality_keys)


@dataclass(frozen=True)
class GrootConfig:
    """Where the server is and how to talk to it.

    Attributes:
        address: ``tcp://HOST:PORT`` of the server's REP socket.
        layout: ``"n1.5"`` flat keys or ``"n1.6"`` nested modalities (N1.6 and later).
        cameras: the complete camera mapping, handprior camera → server camera name (without ``video.``);
            cameras not listed are never sent.
        api_token: the token the server checks, or ``None``.
        timeout_s: seconds to wait for each send and for each reply before :class:`PolicyTimeout`.
    """

    address: str
    layout: Layout = "n1.5"
    cameras: Mapping[str, str] = field(default_factory=lambda: dict(DEFAULT_CAMERAS))
    api_token: str | None = None
    timeout_s: float = DEFAULT_TIMEOUT_S

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {self.layout!r}")
        if not 0 < self.timeout_s < float("inf"):  # nan and inf too: zmq needs finite milliseconds
            raise ValueError(f"timeout must be a positive number of seconds, got {self.timeout_s!r}")
        if not self.cameras:
            raise ValueError("the camera mapping is empty")
        for source, target in self.cameras.items():
            if source not in HANDPRIOR_CAMERAS:
                known = ", ".join(HANDPRIOR_CAMERAS)
                raise ValueError(f"unknown camera {source!r} in the camera mapping (cameras: {known})")
            if not target or any(c.isspace() or c in ",=" for c in target):
                raise ValueError(f"bad server camera name {target!r} for {source}")
        targets = list(self.cameras.values())
        if len(set(targets)) != len(targets):
            raise ValueError(f"two cameras map to the same server camera: {dict(self.cameras)}")
        if self.api_token == "":
            raise ValueError("the API token is empty")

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
        if "timeout" in options:
            try:
                kwargs["timeout_s"] = float(options["timeout"])
            except ValueError:
                raise ValueError(f"timeout must be seconds, got {options['timeout']!r}") from None
        if "token" in options and "token_env" in options:
            raise ValueError("give token or token_env, not both")
        if "token" in options:
            kwargs["api_token"] = options["token"]
        if "token_env" in options:
            variable = options["token_env"]
            if variable not in os.environ:
                raise ValueError(f"token_env: environment variable {variable!r} is not set")
            kwargs["api_token"] = os.environ[variable]
        return cls(**kwargs)


def parse_camera_mapping(text: str) -> dict[str, str]:
    """Parse ``cam_high=rs_view,cam_left_wrist=left_wrist`` (a leading ``video.`` on a target is dropped)."""
    mapping: dict[str, str] = {}
    for pair in text.split(","):
        source, sep, target = (part.strip() for part in pair.partition("="))
        if not sep or not source or not target:
            raise ValueError(f"camera mapping {pair!r} is not HANDPRIOR_CAMERA=SERVER_CAMERA")
        if source in mapping:
            raise ValueError(f"camera {source!r} mapped twice")
        mapping[source] = target.removeprefix("video.")
    return mapping


# --- wire encoding --------------------------------------------------------------------------------------


def _encode(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        buffer = io.BytesIO()
        np.save(buffer, obj, allow_pickle=False)
        return {"__ndarray_class__": True, "as_npy": buffer.getvalue()}
    raise TypeError(f"cannot send a {type(obj).__name__} to a GR00T server")


def _decode_custom(obj: dict) -> Any:
    if "__ndarray_class__" in obj:
        raw = obj.get("as_npy")
        if not isinstance(raw, bytes):
            raise PolicyProtocolError("an ndarray in the reply carries no as_npy bytes")
        try:
            array = np.load(io.BytesIO(raw), allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise PolicyProtocolError(
                f"an ndarray in the reply is not a .npy array loadable without pickle ({exc}); refused — "
                "handprior never unpickles network payloads"
            ) from None
        if not isinstance(array, np.ndarray):  # np.load also opens .npz archives
            raise PolicyProtocolError("an ndarray in the reply is not a single .npy array")
        return array
    if "__ModalityConfig_class__" in obj:
        raw = obj.get("as_json")
        try:
            # N1.5 servers send a JSON string, N1.6 servers the JSON object itself.
            fields = json.loads(raw) if isinstance(raw, str) else raw
        except ValueError as exc:
            raise PolicyProtocolError(f"a modality config is not valid JSON: {exc}") from None
        if not isinstance(fields, dict):
            raise PolicyProtocolError(f"a modality config is {type(fields).__name__}, expected a JSON object")
        delta, keys = fields.get("delta_indices"), fields.get("modality_keys")
        if not (isinstance(delta, list) and all(isinstance(d, int) for d in delta)):
            raise PolicyProtocolError(f"a modality config has bad delta_indices {delta!r}")
        if not (isinstance(keys, list) and keys and all(isinstance(k, str) for k in keys)):
            raise PolicyProtocolError(f"a modality config has bad modality_keys {keys!r}")
        return ModalityConfig(delta_indices=tuple(delta), modality_keys=tuple(keys), fields=fields)
    return obj


def _looks_pickled(message: bytes) -> bool:
    # A pickle of protocol 2+ opens with PROTO (0x80) and the protocol number; torch.save writes a zip
    # archive. Neither is valid msgpack (0x80 is an empty map, which must then be the whole message).
    pickle_header = len(message) >= 2 and message[0] == 0x80 and 2 <= message[1] <= 5
    return pickle_header or message.startswith(b"PK\x03\x04")


def _unpack(message: bytes) -> Any:
    if _looks_pickled(message):
        raise PolicyProtocolError(
            "the reply is a pickled payload (a torch/pickle serializer?); refused — handprior never unpickles "
            "network payloads: run a server that speaks msgpack"
        )
    try:
        return msgpack.unpackb(message, object_hook=_decode_custom)
    except (ValueError, TypeError, msgpack.UnpackException) as exc:
        raise PolicyProtocolError(f"the reply is not valid msgpack ({type(exc).__name__}: {exc})") from None


# --- the policy -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Keys:
    """What one ``get_action`` request carries, settled once per server (bare names, no prefixes)."""

    cameras: Mapping[str, str]
    state_groups: tuple[str, ...]
    language_key: str


class GrootPolicy:
    """:class:`~handprior.policies.base.Policy` backed by a GR00T inference server.

    Construction does not touch the network (ZMQ connects lazily). The first :meth:`act` asks for the
    server's modality config once. Every request either completes or raises :class:`PolicyTimeout` within
    ``timeout_s`` per send and per reply, after which the REQ socket is replaced (a REQ socket that missed
    a reply cannot send again), so the next request works once the server is back. Malformed replies and
    server-side errors raise :class:`PolicyProtocolError`. Build it in the process that uses it: a ZMQ
    context does not survive a fork.
    """

    def __init__(self, config: GrootConfig) -> None:
        self.config = config
        self._context = zmq.Context()
        self._socket = self._new_socket()
        self._modality: dict[str, ModalityConfig] | None = None
        self._modality_fetched = False
        self._keys: _Keys | None = None

    @classmethod
    def from_spec(cls, spec: PolicySpec, **context: Any) -> GrootPolicy:
        """Registry factory for ``groot:`` specs; ``context`` carries nothing a remote policy needs."""
        return cls(GrootConfig.from_spec(spec))

    # -- transport --

    def _new_socket(self) -> zmq.Socket:
        socket = self._context.socket(zmq.REQ)
        timeout_ms = max(1, round(self.config.timeout_s * 1000))
        socket.setsockopt(zmq.LINGER, 0)  # closing must never wait for a dead server
        socket.setsockopt(zmq.RCVTIMEO, timeout_ms)
        socket.setsockopt(zmq.SNDTIMEO, timeout_ms)
        socket.connect(self.config.address)
        return socket

    def _replace_socket(self) -> None:
        self._socket.close(linger=0)
        self._socket = self._new_socket()

    def _call(self, endpoint: str, data: Any = None, *, with_data: bool = True) -> Any:
        request: dict[str, Any] = {"endpoint": endpoint}
        if with_data:
            request["data"] = data
        if self.config.api_token is not None:
            request["api_token"] = self.config.api_token
        payload = msgpack.packb(request, default=_encode)
        try:
            self._socket.send(payload)
            message = self._socket.recv()
        except zmq.Again:
            self._replace_socket()
            raise PolicyTimeout(
                f"GR00T server {self.config.address} did not answer {endpoint!r} within {self.config.timeout_s:g} s"
            ) from None
        except zmq.ZMQError as exc:  # the transport failed (e.g. the peer's network went away): transient
            self._replace_socket()
            raise PolicyConnectionLost(f"GR00T server {self.config.address}, {endpoint!r}: {exc}") from None
        except BaseException:
            # Interrupted mid-exchange (e.g. Ctrl-C): the REQ socket is stuck waiting for a reply.
            self._replace_socket()
            raise
        where = f"GR00T server {self.config.address}, {endpoint!r}"
        if message == b"ERROR":
            raise PolicyProtocolError(f"{where}: the server reported an internal error")
        try:
            reply = _unpack(message)
        except PolicyProtocolError as exc:
            raise PolicyProtocolError(f"{where}: {exc}") from None
        if isinstance(reply, dict) and "error" in reply:
            raise PolicyProtocolError(f"{where}: server error: {reply['error']}")
        return reply

    def close(self) -> None:
        """Close the socket and the ZMQ context (the policy is unusable afterwards)."""
        self._socket.close(linger=0)
        self._context.term()

    def __enter__(self) -> GrootPolicy:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- server introspection --

    def ping(self) -> float:
        """Round-trip time of a ``ping`` in seconds; raises :class:`PolicyTimeout` if the server is down."""
        start = time.perf_counter()
        self._call("ping", with_data=False)
        return time.perf_counter() - start

    def modality_config(self) -> dict[str, ModalityConfig] | None:
        """The server's modality config (``video``/``state``/``action``/``language`` → :class:`ModalityConfig`),
        or ``None`` if it offers none. Asked once; a timeout is raised and asked again next time."""
        if not self._modality_fetched:
            try:
                reply = self._call("get_modality_config", with_data=False)
            except PolicyProtocolError as exc:
                # Servers predating the endpoint answer "Unknown endpoint: get_modality_config".
                if "unknown endpoint" not in str(exc).lower():
                    raise
                reply = {}
            if not isinstance(reply, dict) or not all(isinstance(v, ModalityConfig) for v in reply.values()):
                raise PolicyProtocolError(
                    f"GR00T server {self.config.address}: get_modality_config did not return modality configs"
                )
            self._modality = reply or None  # N1.6 servers without a config answer {}
            self._modality_fetched = True
        return self._modality

    def provenance(self) -> dict[str, Any]:
        """What identifies this policy in a run manifest: server, layout, cameras and the modality config.

        ``modality_config_sha256`` hashes the decoded config (canonical JSON); it is ``None`` when the server
        offers no config. The API token is never included.
        """
        modality = self.modality_config()
        described = None if modality is None else {name: dict(m.fields) for name, m in sorted(modality.items())}
        digest = None
        if described is not None:
            canonical = json.dumps(described, sort_keys=True, separators=(",", ":"))
            digest = hashlib.sha256(canonical.encode()).hexdigest()
        return {
            "kind": "groot",
            "address": self.config.address,
            "layout": self.config.layout,
            "cameras": dict(self.config.cameras),
            "timeout_s": self.config.timeout_s,
            "api_token": self.config.api_token is not None,
            "modality_config_sha256": digest,
            "modality_config": described,
        }

    def _request_keys(self) -> _Keys:
        if self._keys is None:
            self._keys = self._settle_keys(self.modality_config())
        return self._keys

    def _settle_keys(self, modality: dict[str, ModalityConfig] | None) -> _Keys:
        cameras = dict(self.config.cameras)
        state_groups = tuple(GROOT_GROUPS)
        language_key = DEFAULT_LANGUAGE_KEY
        if modality is None:
            return _Keys(cameras, state_groups, language_key)

        where = f"GR00T server {self.config.address}"
        for name in ("video", "state"):
            if name in modality and modality[name].delta_indices != (0,):
                raise PolicyProtocolError(
                    f"{where} expects {name} at time offsets {list(modality[name].delta_indices)}; "
                    "handprior sends the current frame only"
                )
        if "video" in modality:
            wanted = modality["video"].bare_keys("video")
            cameras = {source: target for source, target in cameras.items() if target in wanted}
            unmapped = [key for key in wanted if key not in cameras.values()]
            if unmapped:
                raise PolicyProtocolError(
                    f"{where} expects cameras {list(wanted)}, but none of {dict(self.config.cameras)} maps to "
                    f"{unmapped}; map them with the cameras option, e.g. cameras=cam_high={unmapped[0]}"
                )
        if "state" in modality:
            wanted = modality["state"].bare_keys("state")
            foreign = [key for key in wanted if key not in GROOT_GROUPS]
            if foreign:
                raise PolicyProtocolError(
                    f"{where} expects state {foreign}, which the 28-D G1-Dex3 state ({', '.join(GROOT_GROUPS)}) lacks"
                )
            state_groups = wanted
        if "action" in modality:
            missing = [group for group in GROOT_GROUPS if group not in modality["action"].bare_keys("action")]
            if missing:
                raise PolicyProtocolError(
                    f"{where} declares no action {missing}; a G1-Dex3 chunk needs all of {list(GROOT_GROUPS)}"
                )
        if "language" in modality:
            language_key = modality["language"].modality_keys[0]
        return _Keys(cameras, state_groups, language_key)

    # -- the Policy protocol --

    def reset(self, seed: int | None = None) -> None:
        """Start an episode. N1.6 servers get a ``reset``; N1.5 servers keep no episode state.

        ``seed`` is accepted for the policy contract; a remote server's sampling is its own.
        """
        if self.config.layout == "n1.6":
            self._call("reset", {"options": None})

    def act(self, observation: Observation) -> np.ndarray:
        """Query the server: a ``(k, 28)`` float64 chunk of absolute joint targets (radians, DESIGN order).

        Raises ``ValueError`` for an observation that does not follow the policy contract,
        :class:`PolicyTimeout` and :class:`PolicyProtocolError` for the server's failures.
        """
        state, images, task = _checked_observation(observation)
        keys = self._request_keys()
        missing = [source for source in keys.cameras if source not in images]
        if missing:
            raise ValueError(
                f"the observation has no {missing} image(s), which the camera mapping {dict(keys.cameras)} sends; "
                "render them or map only the cameras the server uses (cameras option)"
            )
        if self.config.layout == "n1.5":
            data: dict[str, Any] = {f"video.{target}": images[source][None] for source, target in keys.cameras.items()}
            data.update({f"state.{group}": state[None, GROOT_GROUPS[group]] for group in keys.state_groups})
            data[keys.language_key] = [task]
            reply = self._call("get_action", data)
            blocks = self._flat_action(reply)
        else:
            nested = {
                "video": {target: images[source][None, None] for source, target in keys.cameras.items()},
                "state": {group: state[None, None, GROOT_GROUPS[group]] for group in keys.state_groups},
                "language": {keys.language_key: [[task]]},
            }
            reply = self._call("get_action", {"observation": nested, "options": None})
            blocks = self._nested_action(reply)
        return self._join(blocks)

    # -- replies --

    def _flat_action(self, reply: Any) -> dict[str, np.ndarray]:
        if not isinstance(reply, dict):
            raise self._bad_reply(f"expected a map of action.* arrays, got {type(reply).__name__}")
        missing = [f"action.{group}" for group in GROOT_GROUPS if f"action.{group}" not in reply]
        if missing:
            raise self._bad_reply(f"missing {missing} (reply keys: {sorted(map(str, reply))})")
        return {group: self._block(reply[f"action.{group}"], f"action.{group}", batched=False)
                for group in GROOT_GROUPS}

    def _nested_action(self, reply: Any) -> dict[str, np.ndarray]:
        if not (isinstance(reply, list) and len(reply) == 2 and isinstance(reply[0], dict)):
            raise self._bad_reply("expected [action, info] with action a map of arrays (layout n1.6)")
        action = reply[0]
        missing = [group for group in GROOT_GROUPS if group not in action]
        if missing:
            raise self._bad_reply(f"action lacks {missing} (action keys: {sorted(map(str, action))})")
        return {group: self._block(action[group], group, batched=True) for group in GROOT_GROUPS}

    def _block(self, value: Any, key: str, *, batched: bool) -> np.ndarray:
        if not isinstance(value, np.ndarray):
            raise self._bad_reply(f"{key} is a {type(value).__name__}, expected an ndarray")
        if value.dtype.kind != "f":
            raise self._bad_reply(f"{key} has dtype {value.dtype}, expected floating point")
        expected = "(1, k, 7)" if batched else "(k, 7)"
        if batched:
            if value.ndim != 3 or value.shape[0] != 1:
                raise self._bad_reply(f"{key} has shape {value.shape}, expected {expected}")
            value = value[0]
        if value.ndim != 2 or value.shape[1] != _GROUP_WIDTH or value.shape[0] == 0:
            raise self._bad_reply(f"{key} has shape {value.shape}, expected {expected} with 7 joints")
        return value

    def _join(self, blocks: dict[str, np.ndarray]) -> np.ndarray:
        lengths = {group: block.shape[0] for group, block in blocks.items()}
        if len(set(lengths.values())) != 1:
            raise self._bad_reply(f"action groups have different chunk lengths {lengths}")
        chunk = np.empty((next(iter(lengths.values())), DOF), dtype=np.float64)
        for group, block in blocks.items():
            chunk[:, GROOT_GROUPS[group]] = block
        return chunk

    def _bad_reply(self, problem: str) -> PolicyProtocolError:
        return PolicyProtocolError(f"GR00T server {self.config.address}, 'get_action': malformed reply: {problem}")


def _checked_observation(observation: Observation) -> tuple[np.ndarray, dict[str, np.ndarray], str]:
    """State as float32 ``(28,)``, images as contiguous uint8 ``(H, W, 3)``, and the task, or ``ValueError``."""
    # float32 is what LeRobot datasets store (so what GR00T was trained on) and what N1.6 servers check for.
    state = np.asarray(observation["agent_pos"], dtype=np.float32)
    if state.shape != (DOF,):
        raise ValueError(f"agent_pos has shape {state.shape}, expected ({DOF},)")
    images: dict[str, np.ndarray] = {}
    for name, image in observation.get("pixels", {}).items():
        image = np.asarray(image)
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"image {name!r} is {image.dtype} {image.shape}, expected uint8 (H, W, 3)")
        images[name] = np.ascontiguousarray(image)
    task = observation.get("task")
    if not isinstance(task, str):
        raise ValueError(f"the observation's task is {type(task).__name__}, expected the instruction string")
    return state, images, task
