"""A stand-in GR00T inference server for the client tests: a real ZMQ REP socket on 127.0.0.1.

Written from the protocol description (msgpack maps, ndarrays as ``np.save`` bytes), independently of
``handprior.policies.groot``, so the tests check the client against the wire format and not against itself::

    python tests/groot_server.py --port 0 --mode ok            # prints "READY <port>" once listening

Modes (the three request layouts, each dispatched the way its GR00T server does, so a request of another
layout gets that server's own complaint):
    ok              N1.5, original layout: get_action data is the flat observation
    n15-obs         N1.5, later layout: get_action registered with arg_names ["observations", "config"]
                    ("Missing required argument: observations" otherwise); video frames sent as JPEG bytes are
                    decoded as OpenCV's imdecode(IMREAD_COLOR) does, to BGR channel order
    n16             N1.6 nested layout: the handler is called with **data ({"observation", "options"}), reply
                    [action, info]; a reset endpoint; without a modality config get_modality_config answers {}
    n16-sim         N1.6 started with --use-sim-policy-wrapper (Gr00tSimPolicyWrapper): as n16, but the observation
                    has flat keys ("video.<cam>" (B, T, H, W, 3), "state.<group>", the language key: B strings), the
                    action "action.<group>"; a nested request gets its complaint "Video key 'video.<cam>' must be
                    in observation"
    n16-mnp         n16 with the later N1.6 serializer (msgpack_numpy): arrays as {b"nd", b"type", b"shape",
                    b"data"} both ways, the modality config marked "__ModalityConfig__"
    n15-torch       the N1.5 release (June 2025): TorchSerializer both ways — requests read with torch.load
                    (weights_only=False, as that release does), replies torch.save'd with numpy 1's pickle names
                    (numpy.core.multiarray, as its numpy 1.26 writes them), the modality config as pickled
                    ModalityConfig objects, and the bytes b"ERROR" for every exception
    torch_pickle    n15-torch whose get_action reply holds an object whose unpickling would create ``--marker``
    silent          receives requests and never answers
    die_after=N     like ok, but exits right after answering its N-th get_action
    malformed=KIND  get_action replies are broken: missing | columns | dtype | rows | notarray | garbage | error
    pickle          get_action replies with a pickle whose loading would create ``--marker``
    pickle_npy      get_action replies with an object ndarray whose loading (with pickle) would create ``--marker``
    token=SECRET    like ok, but every request must carry api_token SECRET

Batches: an N1.5 request whose state has rank 3 (``(B, 1, 7)``, video ``(B, 1, H, W, 3)``, B instructions) is
answered with ``(B, k, 7)`` groups, as GR00T N1.5 does; N1.6 requests carry their batch axis B always.

Every mode also answers a ``stats`` endpoint (not GR00T's) with ``{"get_action": N}``, the get_action requests
received so far, so a test can count the client's requests.

The action of group g is ``state_g + OFFSETS[g] + STEP * t`` for chunk row t, so a test can check that the
client split the state and joined the groups in the right places. The server answers ``error`` replies, as
GR00T's does, when a request lacks a camera of ``--video`` or carries one it does not know, when a frame is not
of ``--resolution``, or when a state group has the wrong shape or dtype. It exits by itself after ``--lifetime`` seconds.
"""

from __future__ import annotations

import argparse
import io
import json
import pickle
import sys
import time

import msgpack
import numpy as np
import zmq
from PIL import Image

GROUPS = ("left_arm", "right_arm", "left_hand", "right_hand")
OFFSETS = {"left_arm": 1.0, "right_arm": 2.0, "left_hand": 3.0, "right_hand": 4.0}
STEP = 0.01
HORIZON = 16
TASK: str | None = None
"""The instruction every request must carry (``--task``); ``None``: any non-empty one (the env sends its own)."""
LANGUAGE_KEY = "annotation.human.task_description"
RESOLUTION: tuple[int, int] | None = None
"""(height, width) every frame must have (``--resolution``), refused as GR00T N1.5's VideoCrop refuses a frame
whose size is not the fine-tuning data's; ``None``: any size."""


class _CreatesMarker:
    """Unpickling this object opens (creates) the marker file: proof that a client unpickled it."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def pickled_reply(marker: str) -> bytes:
    """A whole reply pickled, as servers with a pickle-based serializer send."""
    return pickle.dumps({"action.left_arm": _CreatesMarker(marker)}, protocol=pickle.HIGHEST_PROTOCOL)


def pickled_npy_reply(marker: str) -> bytes:
    """A msgpack reply whose arrays are object ndarrays: np.load can read them only by unpickling."""
    buffer = io.BytesIO()
    np.save(buffer, np.array([_CreatesMarker(marker)], dtype=object), allow_pickle=True)
    payload = {"__ndarray_class__": True, "as_npy": buffer.getvalue()}
    return msgpack.packb({f"action.{group}": payload for group in GROUPS})


class ModalityConfig:
    """Stands for gr00t.data.dataset.ModalityConfig, which the N1.5 release's server pickles into its reply."""

    def __init__(self, delta_indices: list[int], modality_keys: list[str]) -> None:
        self.delta_indices, self.modality_keys = delta_indices, modality_keys


def torch_bytes(obj) -> bytes:
    """``torch.save(obj)`` as a server with numpy 1 writes it: its arrays' reconstruct function is named
    ``numpy.core.multiarray._reconstruct`` (numpy 2 writes ``numpy._core``)."""
    import zipfile

    import torch

    buffer = io.BytesIO()
    torch.save(obj, buffer)
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(buffer.getvalue())) as archive, zipfile.ZipFile(out, "w") as rewritten:
        for info in archive.infolist():
            data = archive.read(info.filename)
            if info.filename.endswith("data.pkl"):
                data = data.replace(b"numpy._core.multiarray", b"numpy.core.multiarray")
            rewritten.writestr(info.filename, data)
    return out.getvalue()


def serve_torch(socket, args, cameras: list[str], deadline: float) -> None:
    """The N1.5 release's server loop: torch.load every request, torch.save every reply, b"ERROR" on failure."""
    import torch

    mode = args.mode
    while time.monotonic() < deadline:
        if not socket.poll(50):
            continue
        message = socket.recv()
        try:
            request = torch.load(io.BytesIO(message), weights_only=False)
            endpoint = request.get("endpoint", "get_action")
            if endpoint == "ping":
                result = {"status": "ok", "message": "Server is running"}
            elif endpoint == "get_modality_config":
                configs = modality_config(False, cameras)
                result = {name: ModalityConfig(**json.loads(c["as_json"])) for name, c in configs.items()}
            elif endpoint == "get_action" and mode == "torch_pickle":
                result = {f"action.{group}": _CreatesMarker(args.marker) for group in GROUPS}
            elif endpoint == "get_action":
                result = flat_action(request["data"], cameras)
            else:
                raise ValueError(f"Unknown endpoint: {endpoint}")
            reply = torch_bytes(result)
        except Exception as exc:  # the release prints the traceback and answers only this
            print(f"Error in server: {exc}", file=sys.stderr)
            reply = b"ERROR"
        socket.send(reply)


def _encode(obj):
    if isinstance(obj, np.ndarray):
        buffer = io.BytesIO()
        np.save(buffer, obj, allow_pickle=False)
        return {"__ndarray_class__": True, "as_npy": buffer.getvalue()}
    raise TypeError(type(obj).__name__)


def _decode(obj):
    if "__ndarray_class__" in obj:
        return np.load(io.BytesIO(obj["as_npy"]), allow_pickle=False)
    return obj


def _encode_mnp(obj):
    if isinstance(obj, np.ndarray):
        return {b"nd": True, b"type": obj.dtype.str, b"kind": b"", b"shape": obj.shape, b"data": obj.tobytes()}
    raise TypeError(type(obj).__name__)


def _decode_mnp(obj):
    if obj.get(b"nd") is True:
        return np.frombuffer(obj[b"data"], dtype=np.dtype(obj[b"type"])).reshape(obj[b"shape"])
    return obj


def modality_config(nested: bool, cameras: list[str], marker: str = "__ModalityConfig_class__") -> dict:
    """GR00T's modality config for a G1 with Dex3 hands; N1.5 prefixes keys and sends JSON strings."""

    def keys(prefix: str, names) -> list[str]:
        return list(names) if nested else [f"{prefix}.{name}" for name in names]

    configs = {
        "video": {"delta_indices": [0], "modality_keys": keys("video", cameras)},
        "state": {"delta_indices": [0], "modality_keys": keys("state", GROUPS)},
        "action": {"delta_indices": list(range(HORIZON)), "modality_keys": keys("action", GROUPS)},
        "language": {"delta_indices": [0], "modality_keys": [LANGUAGE_KEY]},
    }
    return {
        name: {marker: True, "as_json": config if nested else json.dumps(config)}
        for name, config in configs.items()
    }


def _check_observation(video: dict, state: dict, language, cameras: list[str], nested: bool,
                       expect_rgb: tuple[float, ...] | None = None) -> int | None:
    """Check one request's observation; returns its batch size B, or ``None`` for an unbatched N1.5 request
    (as GR00T N1.5 decides: a state of rank 3, ``(B, T, D)``, is a batch; N1.6 requests always have B)."""
    if sorted(video) != sorted(cameras):
        raise ValueError(f"expected cameras {sorted(cameras)}, got {sorted(video)}")
    for name, value in [*video.items(), *state.items()]:
        if not isinstance(value, np.ndarray):
            raise ValueError(f"camera {name}: a {type(value).__name__}, not an image array" if name in video
                             else f"state {name}: a {type(value).__name__}, not an array")
    first = state[GROUPS[0]]
    batch = first.shape[0] if nested or first.ndim == 3 else None
    lead = (1,) if batch is None else (batch, 1)
    for name, image in video.items():
        if image.dtype != np.uint8 or image.ndim != len(lead) + 3 or image.shape[: len(lead)] != lead:
            raise ValueError(f"camera {name}: bad image {image.dtype} {image.shape}")
        if RESOLUTION is not None and image.shape[-3:-1] != RESOLUTION:
            raise ValueError(f"Video video.{name} has invalid shape {tuple(image.shape[-3:-1])}, expected {RESOLUTION}")
        mean = image.reshape(-1, 3).mean(axis=0)
        if expect_rgb is not None and np.abs(mean - expect_rgb).max() > 6:
            raise ValueError(f"camera {name}: mean colour {mean.round(1).tolist()} is not {list(expect_rgb)}")
    for group in GROUPS:
        if state[group].dtype != np.float32 or state[group].shape != (*lead, 7):
            raise ValueError(f"state {group}: bad array {state[group].dtype} {state[group].shape}")
    tasks = [t[0] if nested and isinstance(t, list) and len(t) == 1 else t for t in language]
    expected = [[t] for t in tasks] if nested else tasks
    if not (len(tasks) == (batch or 1) and language == expected
            and all(isinstance(t, str) and t and (TASK is None or t == TASK) for t in tasks)):
        raise ValueError(f"unexpected task {language!r}")
    return batch


def _actions(state: dict) -> dict:
    """Action groups ``(B, k, 7)``: each sample's state plus the group's offset plus STEP per row."""
    rows = STEP * np.arange(HORIZON, dtype=np.float32)[:, None]
    return {group: (state[group].reshape(-1, 1, 7) + OFFSETS[group] + rows).astype(np.float32) for group in GROUPS}


def flat_action(data: dict, cameras: list[str], expect_rgb=None) -> dict:
    video = {key.removeprefix("video."): value for key, value in data.items() if key.startswith("video.")}
    state = {group: data[f"state.{group}"] for group in GROUPS}
    batch = _check_observation(video, state, data[LANGUAGE_KEY], cameras, nested=False, expect_rgb=expect_rgb)
    return {f"action.{group}": chunk if batch else chunk[0] for group, chunk in _actions(state).items()}


def _imdecode_color(frame: bytes) -> np.ndarray:
    """What ``cv2.imdecode(np.frombuffer(frame, np.uint8), cv2.IMREAD_COLOR)`` returns: BGR channel order."""
    return np.asarray(Image.open(io.BytesIO(frame)).convert("RGB"))[..., ::-1]


def observations_action(data: dict, cameras: list[str], expect_rgb=None) -> dict:
    """The later N1.5 server: named arguments, then JPEG frames decoded, then the flat observation."""
    arguments = {}
    for name in ("observations", "config"):
        if name not in data:
            raise ValueError(f"Missing required argument: {name}")
        arguments[name] = data[name]
    observations = dict(arguments["observations"])
    for key, value in observations.items():
        if "video" in key:
            observations[key] = np.array([_imdecode_color(f) if isinstance(f, bytes) else f for f in value])
    return flat_action(observations, cameras, expect_rgb)


def nested_action(data: dict, cameras: list[str], expect_rgb=None) -> list:
    def get_action(observation: dict, options: dict | None = None) -> list:
        video, state = observation["video"], observation["state"]
        _check_observation(video, state, observation["language"][LANGUAGE_KEY], cameras, True, expect_rgb)
        return [_actions(state), {}]

    return get_action(**data)  # as N1.6's server calls its handler: a foreign key is Python's TypeError


def sim_action(data: dict, cameras: list[str], expect_rgb=None) -> list:
    """N1.6's Gr00tSimPolicyWrapper: flat keys checked as it asserts them, then the nested policy's action."""

    def get_action(observation: dict, options: dict | None = None) -> list:
        for name in cameras:
            if f"video.{name}" not in observation:
                raise AssertionError(f"Video key 'video.{name}' must be in observation")
        video = {name: observation[f"video.{name}"] for name in cameras}
        state = {group: observation[f"state.{group}"] for group in GROUPS}
        tasks = observation[LANGUAGE_KEY]
        if not isinstance(tasks, list):
            raise AssertionError(f"Language key '{LANGUAGE_KEY}' must be a tuple or list. Got {type(tasks)}")
        _check_observation(video, state, [[t] for t in tasks], cameras, True, expect_rgb)
        return [{f"action.{group}": chunk for group, chunk in _actions(state).items()}, {}]

    return get_action(**data)


def malformed_reply(kind: str, data: dict, cameras: list[str]) -> bytes:
    good = flat_action(data, cameras)
    if kind == "missing":
        del good["action.right_hand"]
    elif kind == "columns":
        good["action.left_hand"] = good["action.left_hand"][:, :6]
    elif kind == "dtype":
        good["action.right_arm"] = good["action.right_arm"].astype(np.int64)
    elif kind == "rows":
        good["action.left_arm"] = good["action.left_arm"][:8]
    elif kind == "notarray":
        good["action.left_arm"] = good["action.left_arm"].tolist()
    elif kind == "garbage":
        return b"\xc1 this is not msgpack"
    elif kind == "error":
        good = {"error": "CUDA out of memory"}
    else:
        raise SystemExit(f"unknown malformed kind {kind!r}")
    return msgpack.packb(good, default=_encode)


def serve(args: argparse.Namespace) -> None:
    mode, _, argument = args.mode.partition("=")
    nested = mode in ("n16", "n16-mnp", "n16-sim")
    mnp = mode == "n16-mnp"
    encode, decode = (_encode_mnp, _decode_mnp) if mnp else (_encode, _decode)
    cameras = args.video.split(",")
    expect_rgb = tuple(float(v) for v in args.expect_rgb.split(",")) if args.expect_rgb else None
    torch_wire = mode in ("n15-torch", "torch_pickle")
    if torch_wire:
        import torch  # noqa: F401  (before READY: importing torch takes seconds, longer than a client waits)
    context = zmq.Context()
    socket = context.socket(zmq.REP)
    socket.setsockopt(zmq.LINGER, 0)
    if args.port:
        socket.bind(f"tcp://127.0.0.1:{args.port}")
    else:
        socket.bind("tcp://127.0.0.1:*")
    port = socket.getsockopt_string(zmq.LAST_ENDPOINT).rsplit(":", 1)[1]
    print(f"READY {port}", flush=True)

    answered_actions = 0
    received_actions = 0
    deadline = time.monotonic() + args.lifetime
    if torch_wire:
        serve_torch(socket, args, cameras, deadline)
    while not torch_wire and time.monotonic() < deadline:
        if not socket.poll(50):
            continue
        request = msgpack.unpackb(socket.recv(), object_hook=decode)
        if mode == "silent":
            continue
        endpoint = request.get("endpoint")
        if mode == "token" and request.get("api_token") != argument:
            socket.send(msgpack.packb({"error": "Unauthorized: Invalid API token"}))
            continue
        try:
            if endpoint == "get_action":
                received_actions += 1
            if endpoint == "stats":
                reply = msgpack.packb({"get_action": received_actions})
            elif endpoint == "ping":
                reply = msgpack.packb({"status": "ok", "message": "Server is running"})
            elif endpoint == "get_modality_config":
                if args.no_modality_config and not nested:
                    raise ValueError("Unknown endpoint: get_modality_config")
                marker = "__ModalityConfig__" if mnp else "__ModalityConfig_class__"
                reply = msgpack.packb({} if args.no_modality_config else modality_config(nested, cameras, marker))
            elif endpoint == "reset" and nested:
                reply = msgpack.packb({})
            elif endpoint == "get_action":
                if mode == "malformed":
                    reply = malformed_reply(argument, request["data"], cameras)
                elif mode == "pickle":
                    reply = pickled_reply(args.marker)
                elif mode == "pickle_npy":
                    reply = pickled_npy_reply(args.marker)
                else:
                    action = {"n16": nested_action, "n16-mnp": nested_action, "n16-sim": sim_action,
                              "n15-obs": observations_action}.get(
                        mode, flat_action)
                    reply = msgpack.packb(action(request["data"], cameras, expect_rgb), default=encode)
            else:
                raise ValueError(f"Unknown endpoint: {endpoint}")
        except (AssertionError, KeyError, ValueError, TypeError) as exc:
            reply = msgpack.packb({"error": str(exc)})  # as GR00T's servers report every exception
        socket.send(reply)
        if endpoint == "get_action":
            answered_actions += 1
            if mode == "die_after" and answered_actions >= int(argument):
                break
    socket.close(linger=500)  # let a die_after server's last reply leave before it exits
    context.term()


def get_action_count(address: str) -> int:
    """Ask a running server at ``address`` (``tcp://HOST:PORT``) how many get_action requests it received."""
    with zmq.Context() as context, context.socket(zmq.REQ) as socket:
        socket.setsockopt(zmq.RCVTIMEO, 10_000)
        socket.connect(address)
        socket.send(msgpack.packb({"endpoint": "stats"}))
        return msgpack.unpackb(socket.recv())["get_action"]


def main() -> None:
    global TASK, RESOLUTION
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--port", type=int, default=0, help="port on 127.0.0.1; 0 picks a free one")
    parser.add_argument("--mode", default="ok")
    parser.add_argument("--video", default="cam_high,cam_left_wrist,cam_right_wrist", help="server camera names")
    parser.add_argument("--no-modality-config", action="store_true", help="answer get_modality_config as unknown")
    parser.add_argument("--expect-rgb", default="", help="R,G,B: every frame's mean colour must be within 6 of it")
    parser.add_argument("--marker", default="", help="file the pickle modes' payload creates when unpickled")
    parser.add_argument("--task", default=None, help="the language instruction requests must carry (default: any)")
    parser.add_argument("--resolution", default="", help="HxW every frame must have (default: any)")
    parser.add_argument("--lifetime", type=float, default=30.0, help="seconds before the server exits by itself")
    args = parser.parse_args()
    if (args.mode.startswith("pickle") or args.mode == "torch_pickle") and not args.marker:
        sys.exit("the pickle modes need --marker")
    TASK = args.task
    RESOLUTION = tuple(int(side) for side in args.resolution.split("x")) if args.resolution else None
    serve(args)


if __name__ == "__main__":
    main()
