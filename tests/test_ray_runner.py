"""The runner on Ray: ``collect --backend ray`` writes the process pool's dataset, and an eval spread over a
local multi-node Ray cluster survives losing a node (issue 17, point 4).

The multi-node test starts a ``ray.cluster_utils.Cluster`` on this machine (a head without CPUs and two
one-CPU nodes), so every episode runs on a worker node, and removes a node while it holds an episode.
"""

from __future__ import annotations

import dataclasses
import filecmp
import logging
import os
import threading
import time
from pathlib import Path

import pytest

from handprior.embodiment import DEFAULT_POSE
from handprior.evaluation import store
from handprior.evaluation.collect import CollectConfig, collect_dataset
from handprior.evaluation.engine import EvaluationPlan, run_evaluation
from handprior.evaluation.rollout import RolloutSettings
from handprior.policies.registry import parse_policy_specs
from handprior.poses.diversified import diversified_poses

ray = pytest.importorskip("ray")

TESTS = Path(__file__).parent
SETTINGS = RolloutSettings(max_steps=80, cameras=("cam_high",), image_size=(32, 32), representations=False)
"""The scripted expert needs no images: one tiny camera, so the episodes spend their time on physics."""


def dataset_files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def assert_same_dataset(a: Path, b: Path) -> None:
    """Every file of the two datasets — parquet, meta, videos — byte for byte."""
    files = dataset_files(a)
    assert files == dataset_files(b)
    assert any(f.endswith(".mp4") for f in files) and any(f.endswith(".parquet") for f in files)
    differ = [f for f in files if not filecmp.cmp(a / f, b / f, shallow=False)]
    assert not differ, f"files that differ: {differ}"


@pytest.mark.slow
def test_collect_on_ray_writes_the_process_pools_dataset(tmp_path):
    """~3.5 min on 2 cores at load ~20 (two collections and a Ray start). Once, run beside other tests, the
    process pool's video of one episode differed from Ray's and from an in-process run of the same seeds (those two
    agreed, and the parquet rows were identical everywhere); the cause is not found yet."""
    poses = {name: diversified_poses()[name] for name in ("pose01", "pose02")}
    config = CollectConfig(poses=poses, locations=("left", "right"), episodes=1, out=tmp_path / "pool",
                           cameras="high", image_size=(32, 32), workers=2, seed=5, pose_jitter=0.03)
    pool = collect_dataset(config)
    on_ray = collect_dataset(dataclasses.replace(config, out=tmp_path / "ray", backend="ray"))
    assert (pool.added, on_ray.added) == (4, 4)
    assert_same_dataset(tmp_path / "pool", tmp_path / "ray")


def comparable(run: Path) -> dict[str, tuple]:
    """Each committed episode's row (without wall-clock times) and its joint logs, by episode id."""
    out = {}
    for row in store.read_episodes(run).to_pylist():
        q, a, _ = store.read_steps(run, [row["episode_id"]])
        fields = tuple(sorted((k, repr(v)) for k, v in row.items() if k not in ("wall_time_s", "policy_time_s")))
        out[row["episode_id"]] = (fields, q.tobytes(), a.tobytes())
    return out


@pytest.mark.slow
def test_eval_over_a_multi_node_cluster_survives_a_lost_node(tmp_path, caplog, monkeypatch):
    """~2–3 min on 2 loaded cores: the cluster's start, and every episode of the plan twice (pool and Ray).

    No clock decides what the lost node was doing: once two episodes are committed the test arms
    ``NodeHoldingPolicy``, whose next episode to start holds on its node until released; the test waits for that
    hold, removes the node holding it and only then releases. So the removed node was running an episode."""
    holds = tmp_path / "holds"
    holds.mkdir()
    # the cluster's nodes and the pool's workers import the policy from here (they inherit the environment)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(TESTS), os.environ.get("PYTHONPATH")])))
    monkeypatch.syspath_prepend(str(TESTS))
    plan = EvaluationPlan(
        policies=tuple(parse_policy_specs([f"held=python:faulty_policies:NodeHoldingPolicy?hold_dir={holds}"])),
        poses={"default": tuple(DEFAULT_POSE), "pose02": diversified_poses()["pose02"]},
        locations=("left", "right"), episodes=2, seed=3, settings=SETTINGS,
    )
    reference = tmp_path / "pool"
    run_evaluation(plan, reference, backend="local", workers=2)  # unarmed: the scripted expert

    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    nodes = [cluster.add_node(num_cpus=1) for _ in range(2)]
    lost: dict = {}

    def remove_the_holding_node() -> None:
        held, deadline = holds / "held", time.monotonic() + 600  # a broken hold fails the test instead of hanging it
        while not held.exists() and time.monotonic() < deadline:  # the armed policy's next episode claims the hold:
            time.sleep(0.05)                                        # six episodes are still to start
        try:
            node = next(n for n in nodes if n.node_id == held.read_text())
            lost.update(committed=comparable(run), node=node.node_id)
            cluster.remove_node(node)
        finally:
            (holds / "release").touch()

    remover = threading.Thread(target=remove_the_holding_node, daemon=True)

    def arm_after_two(task, result, summary) -> None:
        if summary.ran == 2:
            (holds / "arm").touch()
            remover.start()

    run = tmp_path / "ray"
    try:
        ray.init(address=cluster.address, log_to_driver=False)
        cluster.wait_for_nodes()
        with caplog.at_level(logging.WARNING, logger="handprior.evaluation.backends"):
            summary = run_evaluation(plan, run, backend="ray", on_result=arm_after_two)
        remover.join()
    finally:
        (holds / "release").touch()  # never leave a holding episode behind, whatever failed
        ray.shutdown()
        cluster.shutdown()

    assert lost, "no episode held, or its node was not found: see the thread's exception above"
    rerun = [r for r in caplog.records if "was lost" in r.getMessage()]
    assert rerun, "the removed node was holding an episode, which ran again on the other node"
    assert len(lost["committed"]) >= 2
    rows = store.read_episodes(run).to_pylist()
    ids = [row["episode_id"] for row in rows]
    assert len(ids) == len(set(ids)) == len(plan.tasks()) == summary.ran, "every episode committed exactly once"
    assert all(row["attempt"] == 1 and row["status"] == "ok" for row in rows)
    episodes = comparable(run)
    assert all(episodes[eid] == value for eid, value in lost["committed"].items()), "no committed episode lost"
    assert episodes == comparable(reference), "the same episodes as the process pool"
