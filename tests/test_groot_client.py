"""GrootPolicy against real ZMQ server subprocesses (tests/groot_server.py) on 127.0.0.1."""

from __future__ import annotations

import contextlib
import pickle
import re
import selectors
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest

from handprior.embodiment import group_slice
from handprior.policies.base import Policy
from handprior.policies.errors import PolicyError, PolicyProtocolError, PolicyTimeout
from handprior.policies.groot import GrootPolicy
from handprior.policies.groot_config import GrootConfig
from handprior.policies.registry import make_policy, parse_policy_spec

SERVER_SCRIPT = Path(__file__).with_name("groot_server.py")
CAMERAS = ("cam_high", "cam_left_wrist", "cam_right_wrist")
STATE = (np.arange(28) * 0.01 - 0.1).astype(np.float32)
# Must match tests/groot_server.py: action_g[t] = state_g + OFFSET_g + STEP * t over a 16-step chunk.
OFFSETS = {("left", "arm"): 1.0, ("right", "arm"): 2.0, ("left", "hand"): 3.0, ("right", "hand"): 4.0}
STEP, HORIZON = 0.01, 16


@dataclass
class Server:
    process: subprocess.Popen
    port: int

    @property
    def address(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"


@contextlib.contextmanager
def groot_server(*args: str, port: int = 0, startup_s: float = 10.0) -> Iterator[Server]:
    """Run tests/groot_server.py until the block ends (it also exits by itself after its lifetime); ``startup_s``:
    how long it may take to listen (a torch server imports torch first, seconds on a busy machine)."""
    process = subprocess.Popen(
        [sys.executable, str(SERVER_SCRIPT), "--port", str(port), *args], stdout=subprocess.PIPE, text=True
    )
    try:
        with selectors.DefaultSelector() as selector:
            selector.register(process.stdout, selectors.EVENT_READ)
            if not selector.select(timeout=startup_s):
                raise RuntimeError(f"groot_server {args} did not start within {startup_s:g} s")
        line = process.stdout.readline()
        if not line.startswith("READY "):
            raise RuntimeError(f"groot_server {args} failed to start: {line!r}")
        yield Server(process, int(line.split()[1]))
    finally:
        process.kill()
        process.wait(timeout=10)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def observation(cameras=CAMERAS) -> dict:
    return {
        "agent_pos": STATE,
        "pixels": {name: np.full((24, 32, 3), i, dtype=np.uint8) for i, name in enumerate(cameras)},
        "task": "pick the apple",
    }


def expected_chunk() -> np.ndarray:
    chunk = np.tile(STATE.astype(np.float64), (HORIZON, 1)) + STEP * np.arange(HORIZON)[:, None]
    for (side, group), offset in OFFSETS.items():
        chunk[:, group_slice(side, group)] += offset
    return chunk


def client(address: str, **config) -> GrootPolicy:
    config.setdefault("timeout_s", 2.0)
    return GrootPolicy(GrootConfig(address=address, **config))


@pytest.fixture(scope="module")
def ok_server() -> Iterator[Server]:
    with groot_server("--mode", "ok", "--lifetime", "60") as server:
        yield server


@pytest.fixture(scope="module")
def n16_server() -> Iterator[Server]:
    with groot_server("--mode", "n16", "--lifetime", "60") as server:
        yield server


def test_flat_round_trip_splits_state_and_joins_actions(ok_server):
    with client(ok_server.address) as policy:
        assert isinstance(policy, Policy)
        policy.reset()
        chunk = policy.act(observation())
    assert chunk.shape == (HORIZON, 28) and chunk.dtype == np.float64
    np.testing.assert_allclose(chunk, expected_chunk(), atol=1e-5)


def test_nested_round_trip(n16_server):
    with client(n16_server.address, layout="n1.6") as policy:
        policy.reset()
        chunk = policy.act(observation())
        again = policy.act(observation())
    assert chunk.shape == (HORIZON, 28) and chunk.dtype == np.float64
    np.testing.assert_allclose(chunk, expected_chunk(), atol=1e-5)
    np.testing.assert_array_equal(chunk, again)


@pytest.mark.parametrize("layout, prefix", [("n1.5", "video."), ("n1.6", "")])
def test_modality_config_decoded(ok_server, n16_server, layout, prefix):
    server = ok_server if layout == "n1.5" else n16_server
    with client(server.address, layout=layout) as policy:
        modality = policy.modality_config()
        provenance = policy.provenance()
    assert set(modality) == {"video", "state", "action", "language"}
    assert modality["video"].modality_keys == tuple(prefix + c for c in CAMERAS)
    assert modality["video"].bare_keys("video") == CAMERAS
    assert modality["action"].delta_indices == tuple(range(HORIZON))
    assert modality["language"].modality_keys == ("annotation.human.task_description",)
    assert provenance["address"] == server.address and provenance["layout"] == layout
    assert re.fullmatch(r"[0-9a-f]{64}", provenance["modality_config_sha256"])
    assert provenance["modality_config"]["state"]["modality_keys"][0].endswith("left_arm")
    assert provenance["api_token"] is False


def test_ping(ok_server):
    with client(ok_server.address) as policy:
        assert 0 < policy.ping() < 2


def test_modality_config_decides_which_cameras_are_sent():
    # The server rejects cameras it does not expect; only the modality config tells the client to drop wrists.
    with groot_server("--mode", "ok", "--video", "cam_high") as server, client(server.address) as policy:
        np.testing.assert_allclose(policy.act(observation()), expected_chunk(), atol=1e-5)


def test_server_without_modality_config_gets_the_mapped_cameras():
    with groot_server("--mode", "ok", "--video", "cam_high", "--no-modality-config") as server:
        with client(server.address) as policy:
            assert policy.modality_config() is None
            assert policy.provenance()["modality_config_sha256"] is None
            with pytest.raises(PolicyProtocolError, match="server error: .*expected cameras"):
                policy.act(observation())
        with client(server.address, cameras={"cam_high": "cam_high"}) as policy:
            np.testing.assert_allclose(policy.act(observation(["cam_high"])), expected_chunk(), atol=1e-5)


def test_camera_mapping_to_server_names():
    with groot_server("--mode", "ok", "--video", "rs_view,left_wrist") as server:
        spec = parse_policy_spec(f"groot:{server.address}?cameras=cam_high=rs_view,cam_left_wrist=left_wrist&timeout=2")
        with make_policy(spec) as policy:
            np.testing.assert_allclose(policy.act(observation()), expected_chunk(), atol=1e-5)
        with client(server.address) as policy:  # default mapping: no camera feeds rs_view
            with pytest.raises(PolicyProtocolError, match=r"cameras=cam_high=rs_view"):
                policy.act(observation())


def test_silent_server_times_out_and_the_recreated_socket_reaches_a_fresh_server():
    port = free_port()
    with client(f"tcp://127.0.0.1:{port}", timeout_s=1.0) as policy:
        with groot_server("--mode", "silent", "--lifetime", "10", port=port):
            start = time.monotonic()
            with pytest.raises(PolicyTimeout, match="did not answer"):
                policy.act(observation())
            assert time.monotonic() - start < 1.0 + 1.0
        with groot_server("--mode", "ok", port=port):
            np.testing.assert_allclose(policy.act(observation()), expected_chunk(), atol=1e-5)


def test_server_that_dies_times_out():
    with groot_server("--mode", "die_after=1") as server, client(server.address, timeout_s=1.0) as policy:
        policy.act(observation())
        server.process.wait(timeout=5)
        start = time.monotonic()
        with pytest.raises(PolicyTimeout):
            policy.act(observation())
        assert time.monotonic() - start < 1.0 + 1.0


@pytest.mark.parametrize(
    "kind, message",
    [
        ("missing", r"missing \['action.right_hand'\]"),
        ("columns", r"action.left_hand has shape \(16, 6\)"),
        ("dtype", r"action.right_arm has dtype int64"),
        ("rows", r"different chunk lengths"),
        ("notarray", r"action.left_arm is a list"),
        ("garbage", r"not valid msgpack"),
        ("error", r"server error: CUDA out of memory"),
    ],
)
def test_malformed_reply_is_a_protocol_error(kind, message):
    with groot_server("--mode", f"malformed={kind}") as server, client(server.address) as policy:
        with pytest.raises(PolicyProtocolError, match=message):
            policy.act(observation())


@pytest.mark.parametrize("mode", ["pickle", "pickle_npy"])
def test_pickled_payload_is_refused_and_never_executed(tmp_path, mode):
    marker = tmp_path / "unpickled"
    with groot_server("--mode", mode, "--marker", str(marker)) as server, client(server.address) as policy:
        with pytest.raises(PolicyProtocolError, match="pickle"):
            policy.act(observation())
    assert not marker.exists()


@pytest.mark.parametrize(
    "load",
    [
        "pickle.loads(groot_server.pickled_reply(marker))",
        "np.load(io.BytesIO(msgpack.unpackb(groot_server.pickled_npy_reply(marker))['action.left_arm']['as_npy']),"
        " allow_pickle=True)",
    ],
    ids=["pickle", "pickle_npy"],
)
def test_pickle_payloads_are_live(tmp_path, load):
    """Control for the refusal test: the payloads really do create the marker when a process unpickles them."""
    marker = tmp_path / "unpickled"
    code = (f"import io, pickle, sys, msgpack, numpy as np; sys.path.insert(0, {str(SERVER_SCRIPT.parent)!r}); "
            f"import groot_server; marker = {str(marker)!r}; {load}")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=20)
    assert marker.exists()


def test_api_token_is_sent_and_checked(monkeypatch):
    with groot_server("--mode", "token=s3cret") as server:
        for token in (None, "wrong"):
            with client(server.address, api_token=token) as policy:
                with pytest.raises(PolicyProtocolError, match="Unauthorized"):
                    policy.act(observation())
        with client(server.address, api_token="s3cret") as policy:
            np.testing.assert_allclose(policy.act(observation()), expected_chunk(), atol=1e-5)
            assert policy.provenance()["api_token"] is True
            assert "s3cret" not in repr(policy.provenance())
        monkeypatch.setenv("HANDPRIOR_TEST_GROOT_TOKEN", "s3cret")
        spec = parse_policy_spec(f"groot:{server.address}?token_env=HANDPRIOR_TEST_GROOT_TOKEN&timeout=2")
        with make_policy(spec) as policy:
            np.testing.assert_allclose(policy.act(observation()), expected_chunk(), atol=1e-5)


def test_spec_is_picklable_and_builds_the_client_in_the_worker(ok_server):
    spec = parse_policy_spec(f"A1=groot:{ok_server.address}?layout=n1.5&timeout=3&token=t")
    spec = pickle.loads(pickle.dumps(spec))  # what a worker process receives
    with make_policy(spec, seed=7) as policy:
        assert isinstance(policy, GrootPolicy)
        assert policy.config == GrootConfig(address=ok_server.address, layout="n1.5", timeout_s=3.0, api_token="t")


def test_bad_observation_fails_before_any_request():
    # Nothing listens on this port: a request would time out instead of failing at once.
    with client(f"tcp://127.0.0.1:{free_port()}", timeout_s=5.0) as policy:
        start = time.monotonic()
        bad_state = dict(observation(), agent_pos=np.zeros(27, np.float32))
        with pytest.raises(ValueError, match=r"agent_pos has shape \(27,\)"):
            policy.act(bad_state)
        bad_image = observation()
        bad_image["pixels"]["cam_high"] = bad_image["pixels"]["cam_high"].astype(np.float32)
        with pytest.raises(ValueError, match="cam_high"):
            policy.act(bad_image)
        assert time.monotonic() - start < 1.0


def test_errors_share_the_policy_error_base():
    assert issubclass(PolicyTimeout, PolicyError) and issubclass(PolicyProtocolError, PolicyError)
    assert issubclass(PolicyTimeout, TimeoutError)


# --- every server variant, the layout detected --------------------------------------------------------------

VARIANTS = {"ok": "n1.5", "n15-obs": "n1.5-obs", "n16": "n1.6", "n16-sim": "n1.6-sim", "n16-mnp": "n1.6"}
"""tests/groot_server.py mode → the layout a client must speak to it."""


@pytest.fixture(scope="module")
def variant_servers() -> Iterator[dict[str, Server]]:
    with contextlib.ExitStack() as stack:
        yield {mode: stack.enter_context(groot_server("--mode", mode, "--lifetime", "300")) for mode in VARIANTS}


@pytest.mark.parametrize("mode", list(VARIANTS))
def test_auto_detects_each_servers_layout_once(variant_servers, mode):
    with client(variant_servers[mode].address) as policy:
        assert policy.config.layout == "auto" and policy.layout is None
        policy.reset()
        np.testing.assert_allclose(policy.act(observation()), expected_chunk(), atol=1e-5)
        assert policy.layout == VARIANTS[mode]
        assert policy.provenance()["layout"] == VARIANTS[mode]
        assert policy.provenance()["layout_requested"] == "auto"
        assert policy.provenance()["array_encoding"] == ("msgpack-numpy" if mode == "n16-mnp" else "npy")
        policy.reset()
        np.testing.assert_allclose(policy.act(observation()), expected_chunk(), atol=1e-5)


def get_action_requests(server: Server) -> int:
    """How many get_action requests the test server has received (its stats endpoint)."""
    import msgpack
    import zmq

    with zmq.Context() as context, context.socket(zmq.REQ) as socket:
        socket.setsockopt(zmq.RCVTIMEO, 5000)
        socket.connect(server.address)
        socket.send(msgpack.packb({"endpoint": "stats"}))
        return msgpack.unpackb(socket.recv())["get_action"]


def test_the_detected_layout_is_kept_for_the_connection():
    with groot_server("--mode", "n15-obs") as server, client(server.address) as policy:
        for _ in range(3):
            policy.reset()
            policy.act(observation())
        # One rejected n1.5 probe, then every query in n1.5-obs at once.
        assert get_action_requests(server) == 1 + 3


@pytest.mark.parametrize("mode", ["ok", "n16"])
def test_auto_detects_a_server_without_modality_config(mode):
    with groot_server("--mode", mode, "--no-modality-config") as server, client(server.address) as policy:
        assert policy.modality_config() is None
        policy.reset()
        np.testing.assert_allclose(policy.act(observation()), expected_chunk(), atol=1e-5)
        assert policy.layout == VARIANTS[mode]


@pytest.mark.parametrize("layout, mode, complaint", [
    ("n1.5", "n15-obs", "Missing required argument: observations"),
    ("n15-obs", "ok", "'state.left_arm'"),
    ("n1.5", "n16", "unexpected keyword argument"),
    ("n1.6", "n16-sim", "Video key 'video.cam_high' must be in observation"),
    ("n16-sim", "n16", "'video'"),
])
def test_a_named_layout_is_used_as_named(variant_servers, layout, mode, complaint):
    with client(variant_servers[mode].address, layout=layout) as policy:
        with pytest.raises(PolicyProtocolError, match=f"server error: .*{complaint}"):
            policy.act(observation())


def test_arrays_in_the_wrong_encoding_are_rejected_by_the_server(variant_servers):
    with client(variant_servers["n16-mnp"].address, layout="n1.6", array_encoding="npy") as policy:
        policy.reset()
        with pytest.raises(PolicyProtocolError, match="server error: camera .*: a dict, not an image array"):
            policy.act(observation())


def test_msgpack_numpy_object_arrays_are_refused():
    from handprior.policies.groot_wire import unpack

    import msgpack

    good = {b"nd": True, b"type": "<f4", b"kind": b"", b"shape": [2], b"data": np.float32([1, 2]).tobytes()}
    np.testing.assert_array_equal(unpack(msgpack.packb({"a": good}))["a"], [1, 2])
    pickled = {**good, b"kind": b"O", b"type": "|O", b"data": pickle.dumps(np.array([object()], dtype=object))}
    with pytest.raises(PolicyProtocolError, match="needs pickle"):
        unpack(msgpack.packb({"a": pickled}))


def coloured_observation(rgb) -> dict:
    return dict(observation(), pixels={name: np.full((48, 64, 3), rgb, dtype=np.uint8) for name in CAMERAS})


def test_jpeg_frames_decode_on_the_server_to_the_rgb_that_was_sent():
    rgb = (200, 90, 30)
    with groot_server("--mode", "n15-obs", "--expect-rgb", "200,90,30") as server:
        spec = parse_policy_spec(f"groot:{server.address}?jpeg=90&timeout=2")
        with make_policy(spec) as policy:
            np.testing.assert_allclose(policy.act(coloured_observation(rgb)), expected_chunk(), atol=1e-5)
            assert policy.layout == "n1.5-obs" and policy.provenance()["jpeg_quality"] == 90
            # Control: the server's check bites on channels in the wrong order.
            with pytest.raises(PolicyProtocolError, match=r"mean colour \[2\d\.\d*, 9\d"):
                policy.act(coloured_observation(rgb[::-1]))


def test_jpeg_needs_a_server_that_decodes_it(variant_servers):
    with client(variant_servers["n16"].address, jpeg_quality=90) as policy:
        policy.reset()
        with pytest.raises(PolicyProtocolError, match="does not decode JPEG"):
            policy.act(observation())
    with pytest.raises(ValueError, match="only by n1.5-obs"):
        GrootConfig(address="tcp://127.0.0.1:5555", layout="n1.6", jpeg_quality=90)
    with pytest.raises(ValueError, match="1..100"):
        parse_policy_spec("groot:tcp://127.0.0.1:5555?jpeg=0")


def test_jpeg_frames_are_smaller_than_raw_frames():
    from handprior.policies.groot_wire import jpeg_frame

    y, x = np.mgrid[0:128, 0:128]
    image = np.stack([x * 2, y * 2, (x + y)], axis=-1).astype(np.uint8)  # smooth, like a render
    assert len(jpeg_frame(image, 90)) < image.nbytes / 5


@pytest.mark.parametrize("mode", list(VARIANTS))
def test_eval_completes_episodes_against_every_variant_without_naming_the_layout(variant_servers, mode, tmp_path):
    from handprior.cli import _register, app
    from handprior.embodiment import DEFAULT_POSE
    from handprior.poses.posefile import Pose, PoseSet, save_pose_set
    from typer.testing import CliRunner

    _register()
    poses = save_pose_set(PoseSet([Pose("default", DEFAULT_POSE, {"method": "default"})]), tmp_path / "poses.json")
    run = tmp_path / "run"
    result = CliRunner().invoke(app, [
        "eval", "--policy", f"g=groot:{variant_servers[mode].address}?timeout=5", "--poses", str(poses),
        "--locations", "left,right", "--episodes", "1", "--workers", "1", "--max-steps", "16",
        "--image-size", "32", "--no-representations", "--out", str(run)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    from handprior.evaluation.store import read_episodes

    rows = read_episodes(run).to_pylist()
    assert [(r["status"], r["error"]) for r in rows] == [("ok", "")] * 2
    assert all(r["n_steps"] > 0 for r in rows)  # the server's chunks were executed (it may knock the apple off)


# --- the N1.5 release: TorchSerializer, read with weights_only ---------------------------------------------


def test_the_n15_release_torch_serializer_is_detected_and_spoken(tmp_path):
    # A generous timeout: the server's first torch.save/torch.load warm up torch, seconds on a busy machine.
    with groot_server("--mode", "n15-torch", startup_s=60) as server, client(server.address, timeout_s=15) as policy:
        policy.reset()
        np.testing.assert_allclose(policy.act(observation()), expected_chunk(), atol=1e-5)
        np.testing.assert_allclose(policy.act(observation()), expected_chunk(), atol=1e-5)
        provenance = policy.provenance()
    assert provenance["serializer"] == "torch" and provenance["layout"] == "n1.5"
    assert provenance["modality_config"] is None  # pickled gr00t objects: not loaded


def test_the_n15_release_reports_its_failure_by_name():
    # The release answers b"ERROR" to every exception; here the server lacks the camera sent as rs_view.
    with groot_server("--mode", "n15-torch", "--video", "cam_high", startup_s=60) as server:
        with client(server.address, cameras={"cam_high": "rs_view"}, timeout_s=15) as policy:
            with pytest.raises(PolicyProtocolError, match=r"N1.5 release server \(TorchSerializer\) failed"):
                policy.act(observation())


def test_a_torch_reply_holding_a_non_array_is_refused_without_unpickling(tmp_path):
    marker = tmp_path / "unpickled"
    with groot_server("--mode", "torch_pickle", "--marker", str(marker), startup_s=60) as server, \
            client(server.address, timeout_s=15) as policy:
        with pytest.raises(PolicyProtocolError, match=r"needs \S*open.*refused without loading it"):
            policy.act(observation())
    assert not marker.exists()


def test_the_torch_pickle_payload_is_live(tmp_path):
    """Control for the refusal test: torch.load without weights_only runs the payload and creates the marker."""
    marker = tmp_path / "unpickled"
    code = (f"import io, sys, torch; sys.path.insert(0, {str(SERVER_SCRIPT.parent)!r}); import groot_server; "
            f"payload = groot_server.torch_bytes({{'a': groot_server._CreatesMarker({str(marker)!r})}}); "
            "torch.load(io.BytesIO(payload), weights_only=False)")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
    assert marker.exists()


@pytest.mark.parametrize("mode", ["n16", "n16-sim"])
def test_a_batch_reaches_each_n16_layout_with_each_episode_in_its_row(mode):
    with groot_server("--mode", mode) as server, contextlib.ExitStack() as stack:
        policies = [stack.enter_context(client(server.address)) for _ in range(3)]
        for policy in policies:
            policy.reset()
        observations = [dict(observation(), agent_pos=STATE + np.float32(0.001 * i)) for i in range(3)]
        chunks = GrootPolicy.act_batch(policies, observations)
        assert [policy.layout for policy in policies] == [VARIANTS[mode]] * 3
    for i, chunk in enumerate(chunks):
        np.testing.assert_allclose(chunk, expected_chunk() + 0.001 * i, atol=1e-5)


# --- frame size and rendered cameras ----------------------------------------------------------------------


def test_a_refused_frame_size_is_reported_with_the_image_size_to_use():
    with groot_server("--mode", "ok", "--resolution", "48x64") as server, client(server.address) as policy:
        with pytest.raises(PolicyProtocolError, match=r"expected \(48, 64\); the model needs 48x64 frames: "
                           r"evaluate with --image-size 48x64"):
            policy.act(observation())  # 24x32 frames
        np.testing.assert_allclose(policy.act(coloured_observation((1, 2, 3))), expected_chunk(), atol=1e-5)


def test_the_client_declares_the_cameras_it_sends_so_only_those_render():
    from handprior.evaluation.rollout import rendered_cameras

    with client("tcp://127.0.0.1:1", cameras={"cam_high": "rs_view"}) as policy:
        assert rendered_cameras(policy, CAMERAS, recording=False) == ("cam_high",)
    with groot_server("--mode", "n16", "--video", "cam_high") as server, client(server.address) as policy:
        assert rendered_cameras(policy, CAMERAS, recording=False) == CAMERAS  # nothing known of the server yet
        policy.reset()
        policy.act(observation())
        assert rendered_cameras(policy, CAMERAS, recording=False) == ("cam_high",)  # its modality config lists one


@pytest.mark.parametrize("mode", ["ok", "n16-sim"])
def test_eval_renders_non_square_frames_at_the_size_the_server_needs(mode, tmp_path):
    from handprior.cli import _register, app
    from handprior.embodiment import DEFAULT_POSE
    from handprior.evaluation.store import read_episodes
    from handprior.poses.posefile import Pose, PoseSet, save_pose_set
    from typer.testing import CliRunner

    _register()
    poses = save_pose_set(PoseSet([Pose("default", DEFAULT_POSE, {"method": "default"})]), tmp_path / "poses.json")
    with groot_server("--mode", mode, "--video", "cam_high", "--resolution", "24x40") as server:
        result = CliRunner().invoke(app, [
            "eval", "--policy", f"g=groot:{server.address}?timeout=5", "--poses", str(poses), "--locations", "left",
            "--episodes", "1", "--workers", "1", "--max-steps", "16", "--image-size", "24x40", "--no-representations",
            "--out", str(tmp_path / "run")], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert [(r["status"], r["error"]) for r in read_episodes(tmp_path / "run").to_pylist()] == [("ok", "")]


def test_eval_refuses_a_malformed_image_size(tmp_path):
    from handprior.cli import _register, app
    from typer.testing import CliRunner

    _register()
    for bad, message in (("24by40", "is not S or HxW"), ("8x40", "must be 16 to")):
        result = CliRunner().invoke(app, ["eval", "--policy", "scripted", "--poses", str(tmp_path / "p.json"),
                                          "--image-size", bad, "--out", str(tmp_path / "run")])
        assert result.exit_code != 0 and message in result.output, result.output


def test_a_torch_too_old_for_the_allowlist_is_refused_naming_the_release_and_the_fix(monkeypatch):
    import torch

    from handprior.policies.groot_torch import unpack_torch

    monkeypatch.setattr(torch, "__version__", "2.5.1")
    with pytest.raises(PolicyProtocolError, match=r"N1.5 release server \(TorchSerializer\).*torch 2.6 or later "
                       r"\(this is 2.5.1\): upgrade torch"):
        unpack_torch(b"")
