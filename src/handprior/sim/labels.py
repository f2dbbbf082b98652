"""Automatic episode labels: success, failure stage, which hand attempted, crossing, indecision.

The labeller sees one :class:`StepFacts` per control step (what the physics says about the apple and the
hands) and keeps the episode's label. It knows nothing about MuJoCo, so it can be tested on constructed facts.

Stages, in order (an episode's ``stage`` is the furthest it reached; a success ends in ``done``):

``reach``      no hand holds the apple yet; an episode in which nothing touches the apple ends here.
``transport``  a hand holds the apple off the table (in contact, apple ≥ :data:`LIFT_HEIGHT` above rest).
``release``    the held apple is over the plate (centre within the plate's radius).
``lift``       the apple rests on the plate (touching it, centre within its radius, slower than
               :data:`REST_SPEED`), touched by no hand.
``done``       after that, the releasing hand's grasp site is ≥ :data:`ARM_LIFT_HEIGHT` above the apple
               while the apple still rests on the plate: the paper's success criterion (grasp → transport
               → release on the plate → arm lifted). An apple rolling across the plate does not rest on it.

The apple leaving the table (falling below the table top) ends the episode as a failure.

``hand`` is the first hand to *attempt*: its grasp site within :data:`APPROACH_RADIUS` of the apple centre or
touching the apple; both at the same step → ``bimanual``; never → ``none``. ``wrong_hand`` is an attempt by
the hand contralateral to the apple's side (never for ``center``). ``bimanual_indecision``: within the decision
window (the first :data:`INDECISION_WINDOW` steps) both grasp sites come within :data:`INDECISION_RADIUS` of the
apple and no hand takes hold of it.

``hand_mode`` is the early hand mode (the paper's h): within the decision window, the first hand whose grasp
site has come :data:`HAND_MODE_MARGIN` closer to the apple than it started (a Cartesian approach, not joint
activity) — ``left`` or ``right``; ``bimanual`` when the other hand's site does so too within
:data:`HAND_MODE_TIE_STEPS` steps of the first; ``undecided`` when no site does within the window
(:class:`HandModeTracker`). ``hand`` stays beside it as the arrival label: a hand that starts towards the apple
and is overtaken by the other has ``hand_mode`` of the first and ``hand`` of the second.

**Settled episodes** (:attr:`Labeller.settled`; the env may end them early, reason ``out_of_reach``): once the
decision window has passed and the apple is *isolated* (:attr:`StepFacts.apple_isolated`: it rests, still, on
the table top, touching nothing else, beyond the reach of every part of both arms — a bound that holds for any
joint angles, :mod:`handprior.sim.reach` — by more than it could still roll), no label can change any more:

* nothing but gravity and the level table top acts on the apple, so it stays isolated: no hand touches it, and
  no grasp site comes within :data:`APPROACH_RADIUS` of it (the isolation requires that margin too);
* so it is never held again: ``grasp_step``, the ``reach`` → ``transport`` → ``release`` stages (they need a
  hand holding it) and, as it never touches nor is over the plate, ``lift`` and ``done`` (success) stay as
  they are; it never leaves the table (``apple_dropped``);
* ``hand`` and ``wrong_hand`` (a hand's first contact or approach) stay as they are, ``none`` included;
* ``bimanual_indecision`` was judged at the last step of the window and ``hand_mode`` watches only the window.

So the label of the episode ended there equals that of the same episode run to its last step.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from handprior import PAPER_WINDOW, STEPS_PER_QUERY
from handprior.vocabulary import HAND_MODE_BIMANUAL, HAND_MODE_UNDECIDED, SIDES, STAGES

APPROACH_RADIUS = 0.06
"""Grasp site to apple centre, metres, that counts as a hand's attempt."""
INDECISION_RADIUS = 0.12
"""Grasp site to apple centre, metres, within which both hands count as competing."""
LIFT_HEIGHT = 0.02
"""Apple height above its resting height, metres, that counts as held off the table."""
ARM_LIFT_HEIGHT = 0.10
"""Height of the releasing hand's grasp site above the apple centre, metres, that counts as the arm lifted."""
REST_SPEED = 0.05
"""Apple speed, m/s, below which an apple touching the plate counts as resting on it."""
INDECISION_WINDOW = PAPER_WINDOW
"""Control steps within which bimanual indecision is judged (the paper's T, 6 s at 20 Hz). Not HandPriorScore's
window (``MetricParams``, 1.5 s by default): both hands approaching the apple and neither grasping cannot be
judged before the hands arrive, and the label is recorded at run time, before any window is chosen."""
HAND_MODE_MARGIN = 0.03
"""Metres a grasp site must come closer to the apple than it started to count as moving towards it (the early
hand mode). Half of :data:`APPROACH_RADIUS`. The scripted expert's idle hand comes < 2 mm closer before the
other hand has set off, and its reaching hand covers 3 cm 4–23 steps after the start (70 when it first rises over
the apple) — each before it arrives (docs/metrics.md, "Early hand mode")."""
HAND_MODE_TIE_STEPS = STEPS_PER_QUERY
"""Control steps within which the second hand's approach still makes the mode ``bimanual``: one policy query at
the default ``--steps-per-query``, so both arms set off towards the apple in the same action chunk."""


@dataclass(frozen=True)
class StepFacts:
    """What one control step's physics says, in world coordinates (metres).

    Attributes:
        apple_position: apple centre.
        site_position: grasp-site position per hand.
        hand_contact: whether any collision geom of the hand touches the apple.
        apple_on_plate: the apple touches the plate and its centre lies within the plate's radius.
        apple_on_support: the apple touches the table or the plate.
        lifted: the apple is ≥ LIFT_HEIGHT above its resting height.
        over_plate: the apple centre lies within the plate's radius (x–y).
        off_table: the apple has fallen below the table top.
        apple_speed: linear speed of the apple centre, m/s.
        goal_reached: a non-pick task's own success rule (:mod:`handprior.sim.tasks.nonpick`) this step;
            ``None`` for pick-type tasks, which the stages below judge.
        apple_isolated: the apple rests still on the table top, touching nothing else, beyond every arm's reach
            (module docstring, "Settled episodes"); only pick-type tasks set it, and only when asked to.
    """

    apple_position: np.ndarray
    site_position: dict[str, np.ndarray]
    hand_contact: dict[str, bool]
    apple_on_plate: bool
    apple_on_support: bool
    lifted: bool
    over_plate: bool
    off_table: bool
    apple_speed: float = 0.0
    goal_reached: bool | None = None
    apple_isolated: bool = False


@dataclass
class EpisodeLabel:
    """The label of one episode (see the module docstring)."""

    apple_location: str
    success: bool = False
    stage: str = "reach"
    hand: str = "none"
    wrong_hand: bool = False
    bimanual_indecision: bool = False
    first_attempt_step: int = -1
    grasp_step: int = -1
    success_step: int = -1
    apple_dropped: bool = False
    hand_mode: str = HAND_MODE_UNDECIDED
    hand_mode_step: int = -1

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Labeller:
    """Accumulates :class:`StepFacts` into an :class:`EpisodeLabel`."""

    apple_location: str
    decision_window: int = INDECISION_WINDOW
    label: EpisodeLabel = field(init=False)
    _t: int = field(init=False, default=0)
    _releasing_hand: str = field(init=False, default="none")
    _holding: str = field(init=False, default="none")
    _competing: dict = field(init=False, default_factory=dict)
    _hand_mode: HandModeTracker = field(init=False)
    settled: bool = field(init=False, default=False)
    """No label can change any more although the episode has neither succeeded nor dropped the apple (module
    docstring, "Settled episodes")."""

    def __post_init__(self) -> None:
        self.label = EpisodeLabel(apple_location=self.apple_location)
        self._competing = {h: False for h in SIDES}
        self._hand_mode = HandModeTracker(self.decision_window)

    @property
    def terminal(self) -> bool:
        """The episode cannot change its outcome any more (success, or the apple left the table)."""
        return self.label.success or self.label.apple_dropped

    def update(self, facts: StepFacts) -> EpisodeLabel:
        label = self._update(facts)
        self.settled = (
            facts.apple_isolated and self._t >= self.decision_window and not label.success and not label.apple_dropped
        )
        return label

    def _update(self, facts: StepFacts) -> EpisodeLabel:
        lab = self.label
        t = self._t
        self._t += 1
        dist = {h: float(np.linalg.norm(facts.site_position[h] - facts.apple_position)) for h in SIDES}
        self._hand_mode.update(t, dist)

        if lab.hand == "none":
            attempting = [h for h in SIDES if facts.hand_contact[h] or dist[h] <= APPROACH_RADIUS]
            if attempting:
                lab.hand = attempting[0] if len(attempting) == 1 else "bimanual"
                lab.first_attempt_step = t
                contralateral = {"left": "right", "right": "left"}.get(self.apple_location)
                lab.wrong_hand = lab.hand == contralateral

        holders = [h for h in SIDES if facts.hand_contact[h]]
        held = bool(holders) and facts.lifted and not facts.apple_on_support
        if held:
            self._holding = holders[0] if len(holders) == 1 else "bimanual"
            if lab.grasp_step < 0:
                lab.grasp_step = t

        if t < self.decision_window:
            for h in SIDES:
                self._competing[h] |= dist[h] <= INDECISION_RADIUS
            if t == self.decision_window - 1:
                self._judge_indecision()

        if facts.off_table:
            lab.apple_dropped = True
            return lab
        if facts.goal_reached is not None:  # a non-pick task: its goal replaces the pick stages
            if facts.goal_reached and not lab.success:
                lab.success, lab.stage, lab.success_step = True, STAGES[-1], t
            return lab

        stage = STAGES.index(lab.stage)
        if stage == 0 and held:
            stage = 1
        if stage == 1 and held and facts.over_plate:
            stage = 2
            self._releasing_hand = self._holding
        resting = facts.apple_on_plate and facts.apple_speed <= REST_SPEED
        if stage == 2 and resting and not holders:
            stage = 3
        if stage == 3:
            hand = self._releasing_hand
            sites = SIDES if hand == "bimanual" else (hand,)
            lifted_arm = all(facts.site_position[h][2] - facts.apple_position[2] >= ARM_LIFT_HEIGHT for h in sites)
            if resting and not holders and lifted_arm:
                stage = 4
                lab.success = True
                lab.success_step = t
        lab.stage = STAGES[max(stage, STAGES.index(lab.stage))]
        return lab

    def finish(self) -> EpisodeLabel:
        """The final label; an episode shorter than the decision window is judged on the steps it had."""
        if self._t < self.decision_window:
            self._judge_indecision()
        self.label.hand_mode, self.label.hand_mode_step = self._hand_mode.mode()
        return self.label

    def _judge_indecision(self) -> None:
        grasped_in_window = 0 <= self.label.grasp_step < self.decision_window
        self.label.bimanual_indecision = all(self._competing.values()) and not grasped_in_window


@dataclass
class HandModeTracker:
    """The early hand mode of one episode from its grasp-site-to-apple distances (see the module docstring).

    Attributes:
        decision_window: steps 0 … decision_window − 1 are watched; later approaches do not count.
        margin: metres of approach (start distance − current distance) that count as moving towards the apple.
        tie_steps: the other hand approaching within this many steps of the first makes the mode bimanual.
    """

    decision_window: int = INDECISION_WINDOW  # the run-time labels share one window (recorded before any T is chosen)
    margin: float = HAND_MODE_MARGIN
    tie_steps: int = HAND_MODE_TIE_STEPS
    _start: dict = field(init=False, default_factory=dict)
    _approached: dict = field(init=False, default_factory=dict)

    def update(self, t: int, distance: dict[str, float]) -> None:
        """Step ``t``'s grasp-site-to-apple distance per hand (metres); step 0 sets the start distances."""
        if not self._start:
            self._start = dict(distance)
        if t >= self.decision_window:
            return
        for hand in SIDES:
            if hand not in self._approached and self._start[hand] - distance[hand] >= self.margin:
                self._approached[hand] = t

    def mode(self) -> tuple[str, int]:
        """``(hand_mode, step)``: the mode and the step its first hand reached the margin (−1 if undecided)."""
        if not self._approached:
            return HAND_MODE_UNDECIDED, -1
        first = min(self._approached, key=self._approached.get)
        step = self._approached[first]
        if len(self._approached) == len(SIDES) and max(self._approached.values()) - step <= self.tie_steps:
            return HAND_MODE_BIMANUAL, step
        return first, step
