"""Small inputs and an in-process ``handprior`` for the bad-input tests and the CLI fuzzer.

:func:`handprior` runs a command line exactly as the installed command does (:func:`handprior.cli.run`: usage
errors as one line, Ctrl-C as one line, a bug as an exception that escapes to the test) with stdout and stderr
captured; the builders write a rollout store and LeRobot datasets of a few short episodes, without the simulator.
"""

from __future__ import annotations

import hashlib
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from handprior.cli import _common, run
from handprior.data.writer import DatasetWriter
from handprior.embodiment import DOF
from handprior.evaluation.store import RolloutStore


@dataclass(frozen=True)
class Ran:
    code: int
    stdout: str
    stderr: str

    @property
    def lines(self) -> list[str]:
        """The non-empty lines on stderr."""
        return [line for line in self.stderr.splitlines() if line.strip()]


def handprior(*args) -> Ran:
    """``handprior ARGS`` in this process; an exception other than the command's own exit propagates."""
    runner = CliRunner()
    width = _common.err.width
    _common.err.width = 10_000  # messages are matched whole: no wrapping
    try:
        with runner.isolation() as (out, err, _):
            code = run([str(a) for a in args])
            sys.stdout.flush()  # print() writes through a buffered wrapper of ``out``
            sys.stderr.flush()
            return Ran(code, out.getvalue().decode(), err.getvalue().decode())
    finally:
        _common.err.width = width


def one_line_failure(ran: Ran, *needles: str, code: int = 1) -> None:
    """Assert ``ran`` failed with ``code`` and one line on stderr holding every needle."""
    assert ran.code == code, (ran.code, ran.stderr)
    assert len(ran.lines) == 1, ran.stderr
    assert "Traceback" not in ran.stderr
    for needle in needles:
        assert needle in ran.stderr, (needle, ran.stderr)


def digests(*roots: Path) -> dict[str, str]:
    """SHA-256 of every file under (or at) ``roots``."""
    found = {}
    for root in roots:
        for path in [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file()):
            found[str(path)] = hashlib.sha256(path.read_bytes()).hexdigest()
    return found


def commit_episode(store: RolloutStore, rng, policy: str, pose: str, location: str, k: int, **fields) -> str:
    """One episode of 30 steps whose apple side's arm moves more (so H is defined)."""
    q = rng.normal(size=(30, DOF)).astype(np.float32)
    delta = rng.normal(size=q.shape).astype(np.float32)
    delta[:, slice(7, 14) if location == "right" else slice(0, 7)] *= 3
    row = dict(policy=policy, pose=pose, pose_values=np.zeros(DOF), apple_location=location, condition="none",
               full_observation=True, episode_index=k, seed=k, status="ok", success=bool(k % 2),
               hand=location if location != "center" else "right", wrong_hand=False, bimanual_indecision=False,
               control_hz=20.0)
    row.update(fields)
    return store.commit_episode(row, {"q": q, "a": q + delta})


def tiny_run_dir(root: Path, episodes: int = 2) -> Path:
    """A rollout store of policy A2 at pose02, apple left and right."""
    rng = np.random.default_rng(5)
    with RolloutStore(root) as store:
        store.write_manifest({"policies": {"A2": "scripted"}})
        for location in ("left", "right"):
            for k in range(episodes):
                commit_episode(store, rng, "A2", "pose02", location, k)
    return root


def tiny_dataset(root: Path, instruction: str | None = None, episodes: int = 3, cameras: str = "high") -> Path:
    """A LeRobot v2.1 dataset of ``episodes`` short episodes (16 px images) of the task ``instruction``."""
    kwargs = {} if instruction is None else {"task": instruction}
    with DatasetWriter(root, fps=20.0, cameras=cameras, image_size=(16, 16), **kwargs) as writer:
        for k in range(episodes):
            rng = np.random.default_rng(k)
            n = 6 + k
            states = rng.normal(size=(n, DOF)).astype(np.float32) * 0.1
            names = ("cam_high",) if cameras == "high" else ("cam_high", "cam_left_wrist", "cam_right_wrist")
            images = {c: rng.integers(0, 256, size=(n, 16, 16, 3), dtype=np.uint8) for c in names}
            metadata = {"policy": "expert", "pose": f"pose{k + 1:02d}", "pose_values": [0.0] * DOF,
                        "apple_location": ("left", "right")[k % 2], "success": True, "hand": ("left", "right")[k % 2],
                        "seed": k}
            writer.add_episode(states, states + 0.01, images, metadata)
    return root
