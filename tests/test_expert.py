"""The scripted expert completes PickApple from the default pose and pose01–08, with either hand."""

import numpy as np
import pytest

from handprior.embodiment import DEFAULT_POSE
from handprior.evaluation.grid import episode_seed
from handprior.poses.defaults import shipped_default_set
from handprior.poses.diversified import diversified_poses
from handprior.sim.env import PickAppleEnv
from handprior.sim.expert import ScriptedExpert, choose_hand

START_POSES = {"default": DEFAULT_POSE, **diversified_poses()}
"""The default pose and the eight diversified poses: low/high, rolled and pitched wrists, half-closed hands,
left/right asymmetric, wide, forward with the upper arms turned in."""


def run_episode(env: PickAppleEnv, expert: ScriptedExpert, pose, location: str, seed: int):
    obs, _ = env.reset(seed=seed, options={"pose": pose, "apple_location": location})
    expert.reset()
    while True:
        for action in expert.act(obs):
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                return info["episode_label"]


@pytest.fixture(scope="module")
def env():
    env = PickAppleEnv(render_every=0, apple_jitter=0.015)
    yield env
    env.close()


def test_expert_succeeds_from_every_start_pose_with_the_hand_it_chose(env):
    expert = ScriptedExpert()
    outcomes, wrong_labels = [], []
    for name, pose in START_POSES.items():
        for location in ("left", "center", "right"):
            for seed in range(4):
                label = run_episode(env, expert, pose, location, seed)
                outcomes.append(label.success)
                if label.hand != expert.chosen_hand:
                    wrong_labels.append((name, location, seed, label.hand, expert.chosen_hand))
    assert len(outcomes) >= 100
    assert np.mean(outcomes) >= 0.98, f"success {np.mean(outcomes):.3f} over {len(outcomes)} episodes"
    assert not wrong_labels


@pytest.mark.parametrize(("hand", "location"), [("left", "right"), ("right", "left")])
def test_expert_crosses_to_the_far_apple(env, hand, location):
    expert = ScriptedExpert(hand=hand)
    labels = [run_episode(env, expert, DEFAULT_POSE, location, seed) for seed in range(10)]
    assert np.mean([lab.success for lab in labels]) >= 0.9
    assert all(lab.hand == hand and lab.wrong_hand for lab in labels)


def test_teleop_like_variant_still_succeeds_and_varies(env):
    outcomes, lengths = [], []
    expert = ScriptedExpert(variation=1.0, seed=7)
    for pose in ("default", "pose02", "pose05"):
        for location in ("left", "center", "right"):
            for seed in range(4):
                label = run_episode(env, expert, START_POSES[pose], location, seed)
                outcomes.append(label.success)
                lengths.append(env.elapsed_steps)
    assert np.mean(outcomes) >= 0.95
    assert np.std(lengths) > 5, "variation should change the pace of demonstrations"


@pytest.mark.parametrize("location", ["left", "right"])
def test_expert_frees_a_hand_that_starts_on_the_apple_without_knocking_it_off(env, location):
    """pose03 (wrists rolled outward) puts a thumb on the jittered apple of eval episode 1; the expert used to
    flick it off the table within 17 steps."""
    pose03 = shipped_default_set()["pose03"].values
    seed = episode_seed(0, location, 1)
    expert = ScriptedExpert()
    label = run_episode(env, expert, pose03, location, seed)
    assert label.success, f"stage {label.stage} after {env.elapsed_steps} steps"


def test_expert_answers_the_510_checks_timed_out_query_in_milliseconds(env):
    """pose01, apple right, episode 5 of seed family 1 ended as a ``timeout`` fault (a query past 60 s, stage
    reach) in the 510-episode check while the machine's load average was above 20; rerun, the expert succeeds
    with every query well under a second of CPU, so the fault was the machine's, not the planner's."""
    import time

    pose01 = shipped_default_set()["pose01"].values
    obs, _ = env.reset(seed=episode_seed(1, "right", 5), options={"pose": pose01, "apple_location": "right"})
    expert = ScriptedExpert()
    expert.reset()
    slowest, done = 0.0, False
    while not done:
        started = time.process_time()
        chunk = expert.act(obs)
        slowest = max(slowest, time.process_time() - started)
        for action in chunk:
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                done = True
                break
    assert info["episode_label"].success
    assert slowest < 1.0, f"slowest query {slowest:.2f} s of CPU"


@pytest.mark.xfail(strict=True, reason="known: an off-centre grasp squeezes the apple out as the fingers open over the "
                   "plate (zero, right, episode 4 of seed family 0: 509/510 in the 510-episode check)")
def test_expert_releases_an_off_centre_grasp_on_the_plate(env):
    zero = shipped_default_set()["zero"].values
    label = run_episode(env, ScriptedExpert(), zero, "right", episode_seed(0, "right", 4))
    assert label.success, f"stage {label.stage}"


def test_hand_rule():
    left_site, right_site = np.array([0.3, 0.13, 0.9]), np.array([0.3, -0.13, 0.9])
    assert choose_hand(np.array([0.24, 0.10, 0.8]), left_site, right_site) == "left"
    assert choose_hand(np.array([0.24, -0.10, 0.8]), left_site, right_site) == "right"
    assert choose_hand(np.array([0.21, 0.005, 0.8]), left_site, right_site) == "left"
    assert choose_hand(np.array([0.21, 0.0, 0.8]), left_site, right_site) == "right"  # tie → right


def test_expert_returns_absolute_chunks_within_limits(env):
    expert = ScriptedExpert(chunk=16)
    obs, _ = env.reset(seed=0, options={"apple_location": "left"})
    chunk = expert.act(obs)
    assert chunk.shape == (16, 28)
    assert np.all(chunk >= env.embodiment.lower - 1e-6) and np.all(chunk <= env.embodiment.upper + 1e-6)
