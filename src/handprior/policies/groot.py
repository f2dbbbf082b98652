"""A client of a GR00T inference server: the policy runs remotely, this adapter speaks its wire protocol.

Transport: ZMQ REQ/REP over TCP; each request is a msgpack map ``{"endpoint": ..., "data": ..., "api_token"?:
...}`` (encoding, decoding and the refusal of pickled payloads: :mod:`handprior.policies.groot_wire`). The N1.5
release server (June 2025) reads only ``torch.save`` bytes and answers ``b"ERROR"`` to anything else: that
answer switches the connection to its format, spoken without unpickling (:mod:`handprior.policies.groot_torch`).

Four request layouts (state in radians, DESIGN order, split by :func:`~handprior.embodiment.group_slice`; built
and read in :mod:`handprior.policies.groot_layouts`):

``n1.5``, the original N1.5 server: ``get_action`` data is the flat observation itself::

    {"video.<cam>": uint8 (1, H, W, 3), "state.left_arm": float32 (1, 7), ..., "state.right_hand": (1, 7),
     "annotation.human.task_description": [task]}
    reply: {"action.left_arm": (k, 7), ..., "action.right_hand": (k, 7)}

``n1.5-obs``, a ``gr00t/eval/robot.py`` variant (``get_action`` registered with the arguments ``observations``
and ``config``; docs/groot.md says where it is found): data is ``{"observations": <the flat observation>,
"config": None}``, the reply as for ``n1.5``. Built with ``encode_video=True``, its server decodes video frames
sent as JPEG bytes (option ``jpeg``): each ``video.<cam>`` is then a list of one JPEG.

``n1.6`` (N1.6 and later), nested modalities with a batch axis B = 1, ``get_action`` data is
``{"observation": ..., "options": None}``, and each episode starts with a ``reset``::

    {"video": {cam: uint8 (1, 1, H, W, 3)}, "state": {"left_arm": float32 (1, 1, 7), ...},
     "language": {"annotation.human.task_description": [[task]]}}
    reply: [action, info] with action {"left_arm": (1, k, 7), ...}

``n1.6-sim``, an N1.6 server started with ``--use-sim-policy-wrapper`` (``Gr00tSimPolicyWrapper``): as ``n1.6``,
but the observation has flat keys — ``{"video.<cam>": (1, 1, H, W, 3), "state.<group>": (1, 1, 7),
"annotation.human.task_description": [task]}`` — and the action ``{"action.<group>": (1, k, 7)}``.

``auto`` (the default) detects the layout once per connection: the modality config tells N1.6 (JSON sent as
an object, bare keys) from N1.5 (a JSON string, ``video.`` keys); between the two layouts of each, and whenever
the config is missing, the server's own complaint about a request of the wrong layout (``Missing required
argument: observations``, an unexpected keyword argument, a missing key) selects the next candidate. An error
that does not name the request's layout is the server's real answer and is raised as it is.

:meth:`GrootPolicy.act_batch` sends the observations of several episodes as one request: the same layouts with
a leading batch axis B (N1.5: video ``(B, 1, H, W, 3)``, state ``(B, 1, 7)``, a list of B instructions — N1.5
takes a rank-3 state for a batch; N1.6: B instead of 1), reply groups ``(B, k, 7)``.

Every reply is joined into one ``(k, 28)`` float64 chunk of absolute joint targets in DESIGN order. When the
server offers ``get_modality_config``, its declared video, state, action and language keys decide what is
sent and checked, so a mismatch is reported before any inference.
"""

from __future__ import annotations

import hashlib
import json
import re
import time
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np
import zmq

from handprior.embodiment import DOF
from handprior.policies.base import Observation
from handprior.policies.errors import PolicyConnectionLost, PolicyProtocolError, PolicyTimeout
from handprior.policies.groot_wire import (
    ModalityConfig,
    pack,
    unpack,
)
from handprior.policies.groot_layouts import (
    GROOT_GROUPS,
    RESET_LAYOUTS,
    MalformedReply,
    RequestKeys,
    action_blocks,
    join_groups,
    request_data,
)
from handprior.policies.groot_torch import ERROR_REPLY, RELEASE, pack_torch, unpack_torch
from handprior.policies.groot_config import (
    AUTO,
    DEFAULT_LANGUAGE_KEY,
    LAYOUTS,
    GrootConfig,
    Layout,
)

if TYPE_CHECKING:
    from handprior.policies.registry import PolicySpec

_WRONG_LAYOUT = re.compile(
    r"missing required argument|unexpected keyword argument|required positional argument|unknown endpoint: reset|"
    r"must contain a '(?:video|state|language)' key|key '(?:video|state)\.[^']+' must be in observation|"
    r"^(?:KeyError: )?'[^']+'$",
    re.IGNORECASE,
)
"""How GR00T servers (and Python beneath them) reject a request whose ``data`` has another layout's shape; a
bare key error is one too (``str(KeyError)`` is the quoted key): which key is missing is the server's business.
N1.6's ``Gr00tPolicy`` asserts "Observation must contain a 'video' key" when sent flat keys; its
``Gr00tSimPolicyWrapper`` "Video key 'video.<cam>' must be in observation" when sent nested ones."""

_RESOLUTION = re.compile(r"has invalid shape \((\d+), (\d+)\), expected \((\d+), (\d+)\)")
"""GR00T N1.5's ``VideoCrop`` refusing a frame whose (height, width) is not that of the fine-tuning data: the only
place a GR00T server states the frame size it needs (no modality config carries it)."""


# --- the policy -----------------------------------------------------------------------------------------


class GrootServerError(PolicyProtocolError):
    """The server answered ``{"error": ...}``; ``server_message`` is that text (plus the fix, when the server
    refused the frame size)."""

    def __init__(self, where: str, server_message: str) -> None:
        size = _RESOLUTION.search(server_message)
        fix = f"; the model needs {size[3]}x{size[4]} frames: evaluate with --image-size {size[3]}x{size[4]}" if size else ""
        super().__init__(f"{where}: server error: {server_message}{fix}")
        self.server_message = server_message

    def __reduce__(self):
        return type(self), (str(self).split(": server error: ", 1)[0], self.server_message)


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
        self._modality_endpoint = True
        self._keys: RequestKeys | None = None
        self._layout: Layout | None = None if config.layout == AUTO else config.layout
        self._reset_sent = False
        self._serializer = "msgpack"  # "torch" once the server answered as the N1.5 release does (groot_torch)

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
        torch_wire = self._serializer == "torch"
        payload = pack_torch(request) if torch_wire else pack(request, self._array_encoding())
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
        if message == ERROR_REPLY:
            if not torch_wire:  # only the N1.5 release answers so, to a request it cannot read: say it its way
                self._serializer = "torch"
                return self._call(endpoint, data, with_data=with_data)
            raise PolicyProtocolError(
                f"{where}: the {RELEASE} failed and, as that release does, sent no message; its console shows the "
                "exception")
        try:
            reply = unpack_torch(message) if torch_wire else unpack(message)
        except PolicyProtocolError as exc:
            raise PolicyProtocolError(f"{where}: {exc}") from None
        if isinstance(reply, dict) and "error" in reply:
            raise GrootServerError(where, str(reply["error"]))
        return reply

    def _array_encoding(self) -> str:
        """The configured array encoding, else the one the server's modality config came in, else ``npy``."""
        if self.config.array_encoding is not None:
            return self.config.array_encoding
        configs = list(self._modality.values()) if self._modality else []
        return configs[0].array_encoding if configs else "npy"

    def close(self) -> None:
        """Close the socket and the ZMQ context (the policy is unusable afterwards)."""
        self._socket.close(linger=0)
        self._context.term()

    def __enter__(self) -> GrootPolicy:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def cameras(self) -> tuple[str, ...]:
        """The handprior cameras this client sends, so an episode renders only these: the mapping's sources, once
        the server's modality config has been read those of them the server lists. Never touches the network."""
        return tuple(self._keys.cameras if self._keys is not None else self.config.cameras)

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
                # Servers predating the endpoint answer "Unknown endpoint: get_modality_config"; the N1.5 release
                # sends gr00t's pickled ModalityConfig objects, which are not loaded (groot_torch).
                if "unknown endpoint" not in str(exc).lower() and self._serializer != "torch":
                    raise
                reply = {}
                self._modality_endpoint = False
            if not isinstance(reply, dict) or not all(isinstance(v, ModalityConfig) for v in reply.values()):
                raise PolicyProtocolError(
                    f"GR00T server {self.config.address}: get_modality_config did not return modality configs"
                )
            self._modality = reply or None  # N1.6 servers without a config answer {}
            self._modality_fetched = True
        return self._modality

    def provenance(self) -> dict[str, Any]:
        """What identifies this policy in a run manifest: server, layout, cameras and the modality config.

        ``layout`` is the layout in use: the configured one, or the one detected (``None`` until the first
        :meth:`act` detected it); ``layout_requested`` is the configured value (``auto`` by default).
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
            "layout": self._layout,
            "layout_requested": self.config.layout,
            "jpeg_quality": self.config.jpeg_quality,
            "array_encoding": self._array_encoding(),
            "serializer": self._serializer,
            "cameras": dict(self.config.cameras),
            "timeout_s": self.config.timeout_s,
            "api_token": self.config.api_token is not None,
            "modality_config_sha256": digest,
            "modality_config": described,
        }

    def _request_keys(self) -> RequestKeys:
        if self._keys is None:
            self._keys = self._settle_keys(self.modality_config())
        return self._keys

    def _settle_keys(self, modality: dict[str, ModalityConfig] | None) -> RequestKeys:
        cameras = dict(self.config.cameras)
        state_groups = tuple(GROOT_GROUPS)
        language_key = DEFAULT_LANGUAGE_KEY
        if modality is None:
            return RequestKeys(cameras, state_groups, language_key)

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
        return RequestKeys(cameras, state_groups, language_key)

    # -- layouts --

    @property
    def layout(self) -> Layout | None:
        """The request layout in use: the configured one, or the detected one (``None`` until detected)."""
        return self._layout

    def _layout_candidates(self) -> tuple[Layout, ...]:
        """The layouts to try, most likely first: the configured or detected one alone, else by the clues of
        the modality config (see the module docstring)."""
        if self._layout is not None:
            return (self._layout,)
        modality = self.modality_config()
        if self._serializer == "torch":  # the N1.5 release takes the flat observation and decodes no JPEG
            if self.config.jpeg_quality is not None:
                raise PolicyProtocolError(
                    f"GR00T server {self.config.address} is a {RELEASE}, which does not decode JPEG frames; drop the "
                    "jpeg option")
            return ("n1.5",)
        if modality is not None:
            nested = any(m.json_object for m in modality.values()) or not any(
                key.startswith(f"{name}.") for name in ("video", "state") if name in modality
                for key in modality[name].modality_keys)
        else:
            nested = self._modality_endpoint  # N1.6 servers without a config answer {}; old N1.5 ones do not know it
        if self.config.jpeg_quality is not None:
            if nested:
                raise PolicyProtocolError(
                    f"GR00T server {self.config.address} speaks N1.6, which does not decode JPEG frames; "
                    "drop the jpeg option")
            return ("n1.5-obs",)
        return ("n1.6", "n1.6-sim", "n1.5", "n1.5-obs") if nested else LAYOUTS

    def _get_action(self, layout: Layout, keys: RequestKeys, state: np.ndarray, images: dict[str, np.ndarray],
                    task: str | list[str]) -> dict[str, np.ndarray]:
        """One ``get_action`` in ``layout``; the reply's action groups, ``(k, 7)`` each. A batch — ``state``
        ``(B, 28)``, images ``(B, H, W, 3)``, ``task`` a list of B instructions — gets ``(B, k, 7)`` groups."""
        if layout in RESET_LAYOUTS and not self._reset_sent:  # the episode began before the layout was known
            self._call("reset", {"options": None})
            self._reset_sent = True
        data = request_data(layout, keys, state, images, task, self.config.jpeg_quality)
        reply = self._call("get_action", data)
        try:
            return action_blocks(layout, reply, len(task) if isinstance(task, list) else None)
        except MalformedReply as exc:
            raise self._bad_reply(str(exc)) from None

    # -- the Policy protocol --

    def reset(self, seed: int | None = None) -> None:
        """Start an episode. N1.6 servers get a ``reset``; N1.5 servers keep no episode state.

        ``seed`` is accepted for the policy contract; a remote server's sampling is its own. While ``auto`` has
        not detected the layout, nothing is sent: the first :meth:`act` sends the reset if the server is N1.6.
        """
        self._reset_sent = False
        if self._layout in RESET_LAYOUTS:
            self._call("reset", {"options": None})
            self._reset_sent = True

    def act(self, observation: Observation) -> np.ndarray:
        """Query the server: a ``(k, 28)`` float64 chunk of absolute joint targets (radians, DESIGN order).

        With ``auto``, the first call detects the layout (trying the next candidate only when the server
        rejects the request's layout) and keeps it for the connection's life.

        Raises ``ValueError`` for an observation that does not follow the policy contract,
        :class:`PolicyTimeout` and :class:`PolicyProtocolError` for the server's failures.
        """
        state, images, task = self._observation(observation)
        return self._join(self._in_layout(lambda layout, keys: self._get_action(layout, keys, state, images, task)))

    @classmethod
    def act_batch(cls, policies: Sequence[GrootPolicy], observations: Sequence[Observation]) -> list[np.ndarray]:
        """One ``get_action`` for the observations of several episodes (``policies[i]`` holds episode i), sent
        on the first policy's connection: the flat N1.5 layouts with a leading batch axis B (video
        ``(B, 1, H, W, 3)``, state ``(B, 1, 7)``, B instructions; GR00T N1.5 takes a rank-3 state for a batch),
        N1.6 nested with batch axis B. An N1.6 episode whose ``reset`` was not sent yet gets it first. JPEG
        frames have no batch axis in GR00T's client, so with ``jpeg`` each observation is its own request."""
        first = policies[0]
        if first.config.jpeg_quality is not None:
            return [first.act(observation) for observation in observations]
        parsed = [first._observation(observation) for observation in observations]
        state = np.stack([p[0] for p in parsed])
        images = {camera: np.stack([p[1][camera] for p in parsed]) for camera in first._request_keys().cameras}
        tasks = [p[2] for p in parsed]

        def send(layout: Layout, keys: RequestKeys) -> dict[str, np.ndarray]:
            if layout in RESET_LAYOUTS:
                for policy in policies:
                    if not policy._reset_sent:
                        first._call("reset", {"options": None})
                        policy._reset_sent = True
            return first._get_action(layout, keys, state, images, tasks)

        blocks = first._in_layout(send)
        for policy in policies:  # the layout is the server's: every episode's instance reports and uses it
            policy._layout = first._layout
        return [first._join({group: block[i] for group, block in blocks.items()}) for i in range(len(tasks))]

    def _observation(self, observation: Observation) -> tuple[np.ndarray, dict[str, np.ndarray], str]:
        """The checked observation; ``ValueError`` if it lacks an image the camera mapping sends."""
        state, images, task = _checked_observation(observation)
        keys = self._request_keys()
        missing = [source for source in keys.cameras if source not in images]
        if missing:
            raise ValueError(
                f"the observation has no {missing} image(s), which the camera mapping {dict(keys.cameras)} sends; "
                "render them or map only the cameras the server uses (cameras option)"
            )
        return state, images, task

    def _in_layout(self, send: Callable[[Layout, RequestKeys], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        """``send(layout, keys)`` in the layout in use; with ``auto`` not yet decided, in each candidate until
        the server accepts one (which is kept)."""
        keys = self._request_keys()
        if self._layout is not None:
            return send(self._layout, keys)
        rejections = []
        for layout in self._layout_candidates():
            try:
                blocks = send(layout, keys)
            except GrootServerError as exc:
                if not _WRONG_LAYOUT.search(exc.server_message):
                    raise
                rejections.append(f"{layout}: {exc.server_message}")
                continue
            self._layout = layout
            return blocks
        raise PolicyProtocolError(
            f"GR00T server {self.config.address} rejected every request layout ({'; '.join(rejections)}); "
            "is it a GR00T N1.5 or N1.6 policy server?"
        )

    # -- replies --

    def _join(self, blocks: dict[str, np.ndarray]) -> np.ndarray:
        try:
            return join_groups(blocks)
        except MalformedReply as exc:
            raise self._bad_reply(str(exc)) from None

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
