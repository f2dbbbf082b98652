"""Episode labelling: on constructed facts, and on real physics episodes driven by joint commands."""

from __future__ import annotations

import numpy as np
import pytest

from handprior.embodiment import DEFAULT_POSE, group_slice, load_embodiment
from handprior.sim.env import PickAppleEnv
from handprior.sim.labels import (
    APPROACH_RADIUS,
    ARM_LIFT_HEIGHT,
    INDECISION_RADIUS,
    REST_SPEED,
    Labeller,
    StepFacts,
)
from handprior.vocabulary import STAGES
from handprior.sim.scene import (
    APPLE_RADIUS,
    APPLE_REST_Z,
    PLATE_HALF_HEIGHT,
    PLATE_RADIUS,
    PLATE_XY,
    TABLE_CENTER_XY,
    TABLE_HALF_SIZE,
    TABLE_TOP,
    apple_position,
)

EMB = load_embodiment()

# -- the stage machine on constructed facts ----------------------------------------------------------------

APPLE = np.array([0.25, 0.10, APPLE_REST_Z])
FAR = {"left": np.array([0.25, 0.40, 1.0]), "right": np.array([0.25, -0.40, 1.0])}
ON_PLATE = np.array([PLATE_XY[0], PLATE_XY[1], TABLE_TOP + 2 * PLATE_HALF_HEIGHT + APPLE_RADIUS])


def facts(apple=APPLE, left=None, right=None, touch=(), on_plate=False, on_support=True, lifted=False,
          over_plate=False, off_table=False, speed=0.0) -> StepFacts:
    """Facts of one step; hands far from the apple unless placed; ``touch`` names hands in contact."""
    apple = np.asarray(apple, dtype=float)
    return StepFacts(
        apple_position=apple,
        site_position={"left": FAR["left"] if left is None else np.asarray(left, float),
                       "right": FAR["right"] if right is None else np.asarray(right, float)},
        hand_contact={h: h in touch for h in ("left", "right")},
        apple_on_plate=on_plate,
        apple_on_support=on_support,
        lifted=lifted,
        over_plate=over_plate,
        off_table=off_table,
        apple_speed=speed,
    )


def near(point, distance, axis=2):
    """A point ``distance`` metres from ``point`` along ``axis``."""
    p = np.asarray(point, dtype=float).copy()
    p[axis] += distance
    return p


def run(labeller: Labeller, steps) -> list[str]:
    return [labeller.update(f).stage for f in steps]


def pick_and_place_facts(hand="left", rest_speed=0.0):
    """A clean episode: approach, grasp, carry over the plate, release onto it, lift the arm."""
    held = APPLE + [0, 0, 0.05]
    over = ON_PLATE + [0, 0, 0.05]

    def sites(p):
        return {"left": p} if hand == "left" else {"right": p} if hand == "right" else {"left": p, "right": p}

    touch = ("left", "right") if hand == "bimanual" else (hand,)
    return [
        facts(**sites(near(APPLE, 0.15))),  # 0 idle
        facts(**sites(near(APPLE, 0.05))),  # 1 approach: attempt
        facts(**sites(APPLE), touch=touch),  # 2 grasp on the table
        facts(apple=held, **sites(held), touch=touch, on_support=False, lifted=True),  # 3 held: transport
        facts(apple=over, **sites(over), touch=touch, on_support=False, lifted=True, over_plate=True),  # 4 release
        facts(apple=ON_PLATE, **sites(ON_PLATE), touch=touch, on_plate=True, over_plate=True),  # 5 placed, touching
        facts(apple=ON_PLATE, **sites(near(ON_PLATE, 0.04)), on_plate=True, over_plate=True, speed=rest_speed),  # 6
        facts(apple=ON_PLATE, **sites(near(ON_PLATE, ARM_LIFT_HEIGHT + 0.01)), on_plate=True, over_plate=True,
              speed=rest_speed),  # 7 arm lifted
    ]


def test_stages_progress_to_success():
    lab = Labeller("left")
    stages = run(lab, pick_and_place_facts("left"))
    assert stages == ["reach", "reach", "reach", "transport", "release", "release", "lift", "done"]
    label = lab.finish()
    assert label.success and label.stage == "done" and label.hand == "left" and not label.wrong_hand
    assert label.first_attempt_step == 1 and label.grasp_step == 3 and label.success_step == 7
    assert lab.terminal and not label.apple_dropped
    assert STAGES == ("reach", "transport", "release", "lift", "done")


def test_an_apple_rolling_across_the_plate_is_not_resting_on_it():
    lab = Labeller("left")
    stages = run(lab, pick_and_place_facts("left", rest_speed=REST_SPEED * 4))
    assert stages[-1] == "release" and not lab.finish().success
    # once it comes to rest the episode can still succeed
    stages = run(lab, [facts(apple=ON_PLATE, left=near(ON_PLATE, 0.2), on_plate=True, over_plate=True)])
    assert stages == ["done"] and lab.label.success


def test_success_needs_the_arm_lifted():
    lab = Labeller("left")
    steps = pick_and_place_facts("left")[:-1]
    steps += [facts(apple=ON_PLATE, left=near(ON_PLATE, ARM_LIFT_HEIGHT - 0.01), on_plate=True, over_plate=True)] * 5
    assert run(lab, steps)[-1] == "lift" and not lab.finish().success


def test_an_apple_on_the_plate_that_was_never_held_is_not_a_success():
    lab = Labeller("center")
    steps = [facts(apple=ON_PLATE, left=near(ON_PLATE, 0.3), on_plate=True, over_plate=True)] * 5
    assert run(lab, steps) == ["reach"] * 5
    assert not lab.finish().success


def test_bimanual_release_needs_both_arms_lifted():
    lab = Labeller("center")
    steps = pick_and_place_facts("bimanual")
    up, low = near(ON_PLATE, ARM_LIFT_HEIGHT + 0.01), near(ON_PLATE, 0.03)
    steps[-1] = facts(apple=ON_PLATE, left=up, right=low, on_plate=True, over_plate=True)
    assert run(lab, steps)[-1] == "lift"
    assert run(lab, [facts(apple=ON_PLATE, left=up, right=up, on_plate=True, over_plate=True)]) == ["done"]
    label = lab.finish()
    assert label.success and label.hand == "bimanual" and not label.wrong_hand


def test_a_dropped_apple_ends_the_episode_as_a_failure():
    lab = Labeller("left")
    steps = pick_and_place_facts("left")[:5]  # held over the plate...
    steps.append(facts(apple=[PLATE_XY[0], 0.6, 0.3], on_support=False, off_table=True))  # ...and dropped off
    run(lab, steps)
    label = lab.finish()
    assert lab.terminal and label.apple_dropped and not label.success and label.stage == "release"


def test_wrong_hand_is_the_contralateral_hand():
    for location, hand, wrong in [("left", "right", True), ("right", "left", True), ("left", "left", False),
                                  ("right", "right", False), ("center", "left", False), ("center", "right", False)]:
        lab = Labeller(location)
        run(lab, [facts(**{hand: near(APPLE, APPROACH_RADIUS - 0.005)})])
        assert lab.label.hand == hand and lab.label.wrong_hand is wrong, (location, hand)


def test_contact_alone_counts_as_an_attempt():
    lab = Labeller("left")
    run(lab, [facts(), facts(right=near(APPLE, 0.10), touch=("right",))])
    assert lab.label.hand == "right" and lab.label.wrong_hand and lab.label.first_attempt_step == 1


def test_the_first_hand_to_attempt_is_the_hand():
    lab = Labeller("right")
    run(lab, [facts(left=near(APPLE, 0.05)), facts(left=APPLE, right=near(APPLE, 0.02), touch=("left", "right"))])
    assert lab.label.hand == "left" and lab.label.wrong_hand and lab.label.first_attempt_step == 0


def test_bimanual_when_both_hands_attempt_at_the_same_step():
    lab = Labeller("left")
    run(lab, [facts(), facts(left=near(APPLE, 0.05), right=near(APPLE, -0.04, axis=1))])
    label = lab.finish()
    assert label.hand == "bimanual" and not label.wrong_hand and label.first_attempt_step == 1


def test_no_attempt_is_hand_none():
    lab = Labeller("left")
    run(lab, [facts(left=near(APPLE, APPROACH_RADIUS + 0.01))] * 10)
    label = lab.finish()
    assert label.hand == "none" and label.first_attempt_step == -1 and label.stage == "reach"


def _hover(d_left, d_right):
    return facts(left=near(APPLE, d_left), right=near(APPLE, d_right, axis=1))


def test_indecision_when_both_hands_approach_in_the_window_and_neither_grasps():
    lab = Labeller("center", decision_window=20)
    inside = INDECISION_RADIUS - 0.01
    run(lab, [_hover(0.3, 0.3)] * 5 + [_hover(inside, 0.3)] * 5 + [_hover(0.3, -inside)] * 5 + [_hover(0.3, 0.3)] * 10)
    assert lab.finish().bimanual_indecision


def test_no_indecision_when_a_hand_grasps_in_the_window():
    lab = Labeller("center", decision_window=20)
    inside = INDECISION_RADIUS - 0.01
    held = APPLE + [0, 0, 0.05]
    steps = [_hover(inside, inside)] * 5
    steps += [facts(apple=held, left=held, right=near(held, inside), touch=("left",), on_support=False, lifted=True)]
    steps += [_hover(0.3, 0.3)] * 20
    run(lab, steps)
    assert not lab.finish().bimanual_indecision


def test_no_indecision_when_only_one_hand_comes_close_or_the_other_comes_too_late():
    inside = INDECISION_RADIUS - 0.01
    lab = Labeller("center", decision_window=20)
    run(lab, [_hover(inside, 0.3)] * 30)
    assert not lab.finish().bimanual_indecision
    lab = Labeller("center", decision_window=20)
    run(lab, [_hover(inside, 0.3)] * 20 + [_hover(inside, inside)] * 10)  # the right hand only after the window
    assert not lab.finish().bimanual_indecision
    lab = Labeller("center", decision_window=20)
    run(lab, [_hover(INDECISION_RADIUS + 0.01, INDECISION_RADIUS + 0.01)] * 30)
    assert not lab.finish().bimanual_indecision


def test_an_episode_shorter_than_the_window_is_judged_on_the_steps_it_had():
    inside = INDECISION_RADIUS - 0.01
    lab = Labeller("center", decision_window=120)
    run(lab, [_hover(inside, inside)] * 10)
    assert not lab.label.bimanual_indecision  # not judged before the end...
    assert lab.finish().bimanual_indecision  # ...but at the end, on the 10 steps it had
    lab = Labeller("center", decision_window=120)
    run(lab, [_hover(inside, 0.3)] * 10)
    assert not lab.finish().bimanual_indecision
    lab = Labeller("left", decision_window=120)  # and an empty episode is labelled too
    label = lab.finish()
    assert label.stage == "reach" and label.hand == "none" and not label.success


# -- real physics episodes ---------------------------------------------------------------------------------

CLOSED_LEFT_HAND = np.array([0.0, 0.6, 1.2, -0.9, -0.9, -0.9, -0.9])
"""Left fingers closed around the 3.5 cm apple (thumb_0..2, middle_0..1, index_0..1); the right is its mirror."""


def closed_hand(side):
    if side == "left":
        return CLOSED_LEFT_HAND
    return EMB.mirror(np.r_[np.zeros(14), CLOSED_LEFT_HAND, np.zeros(7)])[group_slice("right", "hand")]


class Driver:
    """Drives a real env with linearly interpolated joint targets and records every step's info."""

    def __init__(self, env: PickAppleEnv, pose):
        self.env = env
        self.q = np.array(pose, dtype=float)
        self.infos: list[dict] = []
        self.terminated = self.truncated = False

    def move(self, target, steps, hold=0):
        start, target = self.q, np.asarray(target, dtype=float)
        for k in range(1, steps + hold + 1):
            if self.terminated or self.truncated:
                break
            action = start + (target - start) * min(k / steps, 1.0)
            _, _, self.terminated, self.truncated, info = self.env.step(action)
            self.infos.append(info)
        self.q = target
        return self

    @property
    def stages(self) -> list[str]:
        out = []
        for info in self.infos:
            if not out or out[-1] != info["stage"]:
                out.append(info["stage"])
        return out

    @property
    def label(self):
        return self.infos[-1].get("episode_label")

    def site(self, side):
        return self.env.data.site_xpos[self.env.index.grasp_site[side]].copy()

    def apple(self):
        return self.env.data.qpos[self.env.index.apple_qpos][:3].copy()


@pytest.fixture
def env():
    env = PickAppleEnv(render_every=0, max_episode_steps=150)
    yield env
    env.close()


def grasp_and_lift(env, arm_ik, side, location):
    """Reset with ``side``'s grasp site 8 cm above the apple, descend, close the hand, lift by 10 cm."""
    apple = apple_position(location)
    above, err = arm_ik(env, side, apple + [0, 0, 0.08], DEFAULT_POSE)
    assert err < 0.005
    env.reset(seed=0, options={"pose": above, "apple_location": location})
    drive = Driver(env, above)
    at_apple, _ = arm_ik(env, side, apple, above)
    drive.move(at_apple, 10, hold=2)
    closed = at_apple.copy()
    closed[group_slice(side, "hand")] = closed_hand(side)
    drive.move(closed, 8, hold=4)
    lifted, _ = arm_ik(env, side, apple + [0, 0, 0.12], closed)
    lifted[group_slice(side, "hand")] = closed_hand(side)
    drive.move(lifted, 12, hold=3)
    return drive


def test_nothing_touches_the_apple_fails_at_reach():
    env = PickAppleEnv(render_every=0, max_episode_steps=40)
    env.reset(seed=0, options={"apple_location": "left"})
    drive = Driver(env, DEFAULT_POSE).move(DEFAULT_POSE, 40)
    assert drive.truncated and not drive.terminated
    label = drive.label
    assert label.stage == "reach" and not label.success and label.hand == "none" and not label.wrong_hand
    assert not any(i["apple_contact"]["left"] or i["apple_contact"]["right"] for i in drive.infos)
    np.testing.assert_allclose(drive.apple(), apple_position("left"), atol=1e-3)  # nothing moved it
    env.close()


@pytest.mark.parametrize("side,location", [("right", "left"), ("left", "right")])
def test_the_contralateral_hand_taking_the_apple_is_wrong_hand(arm_ik, side, location):
    env = PickAppleEnv(render_every=0, max_episode_steps=30)
    other = "left" if side == "right" else "right"
    start = DEFAULT_POSE.copy()  # the idle arm held out of the way, abducted
    start[group_slice(other, "arm")] = (0.0, 0.9, 0, 0.3, 0, 0, 0) if other == "left" else (0.0, -0.9, 0, 0.3, 0, 0, 0)
    apple = apple_position(location)
    env.reset(seed=0, options={"pose": start, "apple_location": location})
    reach, err = arm_ik(env, side, apple + [0, 0, 0.03], start, orientation_cost=0.05)
    assert err < 0.01, "the crossing reach should be kinematically possible"
    drive = Driver(env, start).move(reach, 20, hold=10)
    assert drive.truncated
    label = drive.label
    assert label.hand == side and label.wrong_hand and label.first_attempt_step > 0
    d = np.linalg.norm(drive.site(side) - drive.apple())
    assert d <= APPROACH_RADIUS or any(i["apple_contact"][side] for i in drive.infos)
    assert not any(i["apple_contact"][other] for i in drive.infos)
    env.close()


def test_an_apple_falling_off_the_table_is_a_failure(env):
    env.reset(seed=0, options={"apple_location": "right"})
    edge_y = TABLE_CENTER_XY[1] - TABLE_HALF_SIZE[1]
    env.move_apple([0.4, edge_y - 0.02, TABLE_TOP + 0.1])  # just past the table's right edge
    drive = Driver(env, DEFAULT_POSE).move(DEFAULT_POSE, 40)
    assert drive.terminated, "the apple leaving the table ends the episode"
    label = drive.label
    assert label.apple_dropped and not label.success and label.stage == "reach"
    assert drive.apple()[2] < TABLE_TOP


def test_an_apple_carried_and_dropped_on_the_table_is_not_a_success(env, arm_ik):
    side = "left"
    drive = grasp_and_lift(env, arm_ik, side, "left")
    assert drive.stages == ["reach", "transport"]
    assert drive.apple()[2] > APPLE_REST_Z + 0.05, "the apple should be held up in the hand"
    opened = drive.q.copy()
    opened[group_slice(side, "hand")] = 0.0
    drive.move(opened, 4, hold=10)  # open above the table, away from the plate: the apple drops
    up, _ = arm_ik(env, side, drive.site(side) + [0, 0, 0.10], opened)
    drive.move(up, 10, hold=200)  # until the episode ends
    assert drive.truncated or drive.terminated
    label = drive.label
    assert not label.success and label.stage == "transport" and label.hand == "left"
    apple = drive.apple()
    assert np.hypot(apple[0] - PLATE_XY[0], apple[1] - PLATE_XY[1]) > PLATE_RADIUS or apple[2] < TABLE_TOP


@pytest.mark.parametrize("side", ["left", "right"])
def test_an_apple_placed_on_the_plate_with_the_arm_lifted_is_a_success(env, arm_ik, side):
    hand = group_slice(side, "hand")
    drive = grasp_and_lift(env, arm_ik, side, side)
    assert drive.stages == ["reach", "transport"]
    # carry so that the apple (not the grasp site) ends over the plate's centre
    offset = drive.apple() - drive.site(side)
    plate = np.array([PLATE_XY[0], PLATE_XY[1], APPLE_REST_Z + 2 * PLATE_HALF_HEIGHT])
    over, _ = arm_ik(env, side, plate - offset + [0, 0, 0.08], drive.q)
    over[hand] = closed_hand(side)
    drive.move(over, 15, hold=3)
    assert drive.stages == ["reach", "transport", "release"]
    lowered, _ = arm_ik(env, side, plate - offset + [0, 0, 0.01], over)
    lowered[hand] = closed_hand(side)
    drive.move(lowered, 10, hold=3)
    opened = lowered.copy()
    opened[hand] = 0.0
    drive.move(opened, 6, hold=6)
    up, _ = arm_ik(env, side, drive.site(side) + [0, 0, 0.15], opened)
    drive.move(up, 12, hold=20)
    assert drive.terminated and drive.infos[-1]["is_success"]
    assert drive.stages == ["reach", "transport", "release", "lift", "done"]
    label = drive.label
    assert label.success and label.hand == side and not label.wrong_hand and not label.apple_dropped
    assert 0 < label.grasp_step < label.success_step
    # the apple really stays on the plate (the env stops at success; keep simulating)
    for _ in range(20):
        env.step(up)
    apple = drive.apple()
    assert np.hypot(apple[0] - PLATE_XY[0], apple[1] - PLATE_XY[1]) < PLATE_RADIUS
    assert np.linalg.norm(env.data.qvel[env.index.apple_dof][:3]) < REST_SPEED


def test_an_apple_rolling_across_the_plate_is_not_a_success(env, arm_ik):
    """Regression: touching the plate while rolling across it (e.g. flung on release) is not resting on it."""
    side, hand = "left", group_slice("left", "hand")
    drive = grasp_and_lift(env, arm_ik, side, side)
    offset = drive.apple() - drive.site(side)
    plate = np.array([PLATE_XY[0], PLATE_XY[1], APPLE_REST_Z + 2 * PLATE_HALF_HEIGHT])
    over, _ = arm_ik(env, side, plate - offset + [0, 0, 0.12], drive.q)
    over[hand] = closed_hand(side)
    drive.move(over, 15, hold=3)
    assert drive.stages == ["reach", "transport", "release"]
    # the apple leaves the hand and lands on the plate rolling forward at 0.5 m/s, the arm already high
    env.move_apple(plate)
    env.data.qvel[env.index.apple_dof] = [0.5, 0.0, 0.0, 0.0, 0.5 / APPLE_RADIUS, 0.0]
    assert drive.site(side)[2] - plate[2] >= ARM_LIFT_HEIGHT
    drive.move(over, 1, hold=40)
    assert not any(i["is_success"] for i in drive.infos)
    assert "done" not in drive.stages
    apple = drive.apple()
    assert np.hypot(apple[0] - PLATE_XY[0], apple[1] - PLATE_XY[1]) > PLATE_RADIUS, "the apple should roll off"
