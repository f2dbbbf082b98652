"""Episodes whose success has become impossible end early with the labels of the full-length episode.

The recorded cases are real episodes of the scripted expert in which the apple is moved, at rest, at one control
step — a stand-in for a knock: no policy of ours knocks it where no arm reaches, a strip along the table's far
edge (beyond x ≈ 0.63 m; ``benchmarks/early_end.py``) — and the expert then keeps trying to reach it. Each case is
run to its last step and with early ends, and every label must be the same.
"""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from handprior.embodiment import DEFAULT_POSE, JOINT_NAMES
from handprior.sim.labels import INDECISION_WINDOW
from handprior.vocabulary import OUT_OF_REACH

FAR = (0.67, 0.0)
"""On the table top, beyond both arms' reach."""
FAR_CORNER = (0.66, 0.40)
NEAR = (0.50, 0.05)
"""On the table top, within reach."""


def _env(end_impossible: bool):
    from handprior.sim.env import PickAppleEnv

    return PickAppleEnv(render_every=0, end_impossible=end_impossible, apple_jitter=0.015)


class Knock:
    """The scripted expert, whose apple is moved to ``to`` (x, y; at rest on the table) when the episode has run
    ``at`` control steps."""

    def __init__(self, env, at: int, to: tuple[float, float], speed: tuple[float, float, float] = (0.0, 0.0, 0.0)):
        from handprior.sim.expert import ScriptedExpert

        self.env, self.at, self.to, self.speed = env, at, to, speed
        self.expert = ScriptedExpert(chunk=8)

    def reset(self, seed=None):
        self.expert.reset(seed=seed)

    def act(self, observation):
        if self.env.elapsed_steps == self.at:
            self.env.move_apple([*self.to, self.env.task_definition.object_rest_z])
            self.env.data.qvel[self.env.index.apple_dof][:3] = self.speed
            observation = {**observation, "environment_state": np.asarray([*self.to, 0.815], np.float32)}
        return self.expert.act(observation)


def _run(end_impossible: bool, location: str, seed: int, at: int, to, speed=(0.0, 0.0, 0.0)):
    """An episode through the runner (8 steps per query): its row and its steps."""
    from handprior.evaluation.grid import EpisodeTask
    from handprior.evaluation.rollout import RolloutSettings, run_episode

    env = _env(end_impossible)
    settings = RolloutSettings(end_impossible=end_impossible, representations=False)
    task = EpisodeTask("knock", "default", tuple(DEFAULT_POSE), location, "none", 0, seed)
    result = run_episode(task, Knock(env, at, to, speed), env, settings)
    env.close()
    return result


LABELS = ("status", "success", "stage", "hand", "wrong_hand", "bimanual_indecision", "hand_mode")


@pytest.mark.parametrize(("location", "seed", "at", "to"), [
    ("left", 0, 48, FAR),  # held and lifted: stage transport, then knocked out of the hand
    ("right", 1, 8, FAR_CORNER),  # before any hand arrives (hand none), ended at the window's end
    ("center", 2, 160, FAR),  # after the decision window, ended at once
])
def test_an_episode_ended_early_has_the_labels_of_the_full_one(location, seed, at, to):
    full = _run(False, location, seed, at, to)
    early = _run(True, location, seed, at, to)
    assert full.row["n_steps"] == 300 and full.row["early_end"] is None and full.row["steps_saved"] == 0
    assert early.row["early_end"] == OUT_OF_REACH
    assert INDECISION_WINDOW - 1 <= early.row["n_steps"] < 300
    assert early.row["steps_saved"] == 300 - early.row["n_steps"]
    assert {k: early.row[k] for k in LABELS} == {k: full.row[k] for k in LABELS}
    assert not full.row["success"]
    # the same episode up to the early end, step for step
    n = early.row["n_steps"]
    assert np.array_equal(early.steps["q"], full.steps["q"][:n])


def test_an_apple_within_reach_or_still_rolling_does_not_end_the_episode():
    """Within reach, success is still possible; an apple rolling towards the far edge is not yet still — it rolls
    off the table (the episode ends there as before) or stops, and only then may it be judged."""
    for to, speed in ((NEAR, (0.0, 0.0, 0.0)), ((0.62, 0.0), (0.6, 0.0, 0.0))):
        full = _run(False, "left", 3, 160, to, speed)
        early = _run(True, "left", 3, 160, to, speed)
        assert {k: early.row[k] for k in (*LABELS, "n_steps")} == {k: full.row[k] for k in (*LABELS, "n_steps")}
        assert early.row["early_end"] is None


def test_reach_bounds_hold_for_any_joint_angles():
    """Every vertex of every arm geom and the grasp site stay within the bounds over random configurations."""
    import mujoco

    from handprior.sim.reach import arm_reach
    from handprior.sim.scene import build_model, scene_index

    model = build_model()
    reach, index = arm_reach(model), scene_index(model)
    data = mujoco.MjData(model)
    ranges = model.jnt_range[[model.joint(n).id for n in JOINT_NAMES]]
    rng = np.random.default_rng(0)
    for side in ("left", "right"):
        root = model.body(f"{side}_shoulder_pitch_link").id
        arm = {b for b in range(model.nbody) if _descends(model, b, root)}
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in arm and model.geom_contype[g]]
        assert len(geoms) > 10
        farthest = site = 0.0
        for _ in range(300):
            data.qpos[index.qpos] = rng.uniform(ranges[:, 0], ranges[:, 1])
            mujoco.mj_kinematics(model, data)
            for g in geoms:
                farthest = max(farthest, _farthest_point(model, data, g, reach.anchor[side]))
            site = max(site, float(np.linalg.norm(data.site_xpos[index.grasp_site[side]] - reach.anchor[side])))
        assert farthest <= reach.body[side] and site <= reach.site[side]
        assert reach.body[side] - farthest < 0.08  # and not so loose that nothing is ever out of reach


def _descends(model, body: int, root: int) -> bool:
    while body not in (0, root):
        body = model.body_parentid[body]
    return body == root


def _farthest_point(model, data, geom: int, anchor: np.ndarray) -> float:
    import mujoco

    if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_MESH:
        return float(np.linalg.norm(data.geom_xpos[geom] - anchor) + model.geom_rbound[geom])
    mesh = model.geom_dataid[geom]
    start = model.mesh_vertadr[mesh]
    vertices = model.mesh_vert[start:start + model.mesh_vertnum[mesh]]
    world = data.geom_xpos[geom] + vertices @ data.geom_xmat[geom].reshape(3, 3).T
    return float(np.linalg.norm(world - anchor, axis=1).max())


def test_the_labeller_settles_only_after_the_decision_window():
    """Before the window's end the hand mode and the indecision may still change: no early end, however isolated."""
    from handprior.sim.labels import Labeller, StepFacts

    labeller = Labeller("left", decision_window=5)
    facts = StepFacts(
        apple_position=np.array([0.67, 0.0, 0.815]),
        site_position={"left": np.array([0.2, 0.2, 0.9]), "right": np.array([0.2, -0.2, 0.9])},
        hand_contact={"left": False, "right": False}, apple_on_plate=False, apple_on_support=True, lifted=False,
        over_plate=False, off_table=False, apple_isolated=True,
    )
    settled = []
    for _ in range(7):
        labeller.update(facts)
        settled.append(labeller.settled)
    assert settled == [False] * 4 + [True] * 3
    labeller.update(StepFacts(**{**facts.__dict__, "apple_isolated": False}))
    assert not labeller.settled


def test_episodes_end_only_after_every_metric_window_of_the_report():
    """Early ends keep every step up to the paper's window, the longest the report's window curve uses."""
    from handprior import PAPER_WINDOW

    assert INDECISION_WINDOW >= PAPER_WINDOW


def test_the_store_records_the_early_end_and_reads_older_stores(tmp_path):
    from handprior.evaluation.store import EPISODES_SCHEMA, RolloutStore, StoreError, read_episodes

    early = _run(True, "left", 0, 48, FAR)
    assert early.row["early_end"] == OUT_OF_REACH
    with RolloutStore(tmp_path / "run") as store:
        eid = store.commit_episode(early.row, early.steps)
        with pytest.raises(StoreError, match="early_end"):
            store.commit_episode({**early.row, "early_end": "bored"}, early.steps)
    [row] = read_episodes(tmp_path / "run").to_pylist()
    assert row["early_end"] == OUT_OF_REACH and row["steps_saved"] == 300 - row["n_steps"]
    # a store written before early ends: the two columns are absent and read as null
    path = tmp_path / "run" / "episodes" / f"{eid}.parquet"
    old = pq.read_table(path).drop_columns(["early_end", "steps_saved"])
    assert old.schema.names == EPISODES_SCHEMA.names[:-2]
    pq.write_table(old, path)
    [row] = read_episodes(tmp_path / "run").to_pylist()
    assert row["early_end"] is None and row["steps_saved"] is None and row["stage"] == early.row["stage"]
