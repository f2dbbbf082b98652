"""Open-loop joint sensitivity: which start-pose joints move a policy's hand choice, measured with queries only.

For each joint j of a base pose q0 the start pose is perturbed to q0 + δ·e_j and q0 − δ·e_j (each checked for
feasibility as `handprior poses check` judges it: joint limits, self-collision, clearance from the scene and the
apple at every location). At every such pose and at q0 itself, the first observation is rendered with the apple
at each location and for several seeds (the seed draws the apple's placement jitter and reseeds the policy), and the policy is queried
*without stepping physics*. Optionally a short closed-loop prefix runs first: ``queries = k`` executes k − 1
chunks in the simulator (``steps_per_query`` rows each, rendering at the queries) before the scored query.

Every sample is scored with the early HandPriorScore of :mod:`handprior.metrics.handprior_score` (the paper's
equations, not restated): the steps are the rows of the scored chunk with q held at the joint state of that
query (no physics, so Δa = a − q is the commanded displacement), preceded by the executed prefix steps with
their real q; σ is pooled over every sample of the run; the window T spans all of a sample's rows.

Per joint and per quantity X ∈ {H, H_prior, H_target} (H: the mean over every sample; H_prior and H_target from
the per-location means μ_x as in the paper) the derivative ∂X/∂q_j, per radian, is the central difference
(X(q0+δe_j) − X(q0−δe_j)) / 2δ; when one side is infeasible, the one-sided difference against q0 (``forward`` or
``backward``); when both are, none (the reason is kept). Its 95 % interval is a percentile bootstrap that
resamples the seeds within each apple location, the same draw for every probe pose, so the differences stay
paired by seed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from handprior.errors import InputError
from handprior.embodiment import ARM_INDICES, DOF, JOINT_NAMES, short_name
from handprior.metrics.bootstrap import equal_strata_draws, percentile_interval
from handprior.metrics.handprior_score import (
    DecisionWindow,
    RaggedSteps,
    h_prior,
    h_target,
    location_codes,
    pooled_scale,
    score_episodes,
)
from handprior import STEPS_PER_QUERY
from handprior.policies.base import Policy, reset_policy
from handprior.sim.layout import APPLE_JITTER
from handprior.vocabulary import APPLE_LOCATIONS

SCHEMA = "handprior.sensitivity/1"
DEFAULT_DELTA_DEG = 3.0
"""Default perturbation δ, degrees: large enough to move a rendered arm by a few pixels, small enough to stay local."""
MAX_DELTA_DEG = 30.0
"""Largest δ, degrees: a tenth of a typical arm joint's range; beyond it a central difference is no derivative."""
DEFAULT_SEEDS = 4
QUANTITIES = ("h", "h_prior", "h_target")
ARM_JOINTS = tuple(ARM_INDICES.tolist())
"""``--joints arms``: the 14 arm joints (:data:`handprior.embodiment.ARM_INDICES`), as a tuple."""

Feasibility = Callable[[np.ndarray], list[str]]


@dataclass(frozen=True)
class SensitivitySettings:
    """How the sensitivity is measured.

    Attributes:
        joints: 28-D indices of the joints perturbed.
        deltas: perturbation sizes δ, radians; the first is the primary one (ranking, ``--json``).
        locations: apple locations of every probe pose.
        seeds: per location; each draws the apple jitter and reseeds the policy, identical for every probe pose.
        apple_jitter: uniform ± jitter of the apple's x and y, metres.
        queries: policy queries per sample; the last is scored open loop, the k − 1 before it run closed loop.
        steps_per_query: control steps executed per query of the closed-loop prefix.
        n_boot, boot_seed: bootstrap replicates and their seed.
    """

    joints: tuple[int, ...] = ARM_JOINTS
    deltas: tuple[float, ...] = (math.radians(DEFAULT_DELTA_DEG),)
    locations: tuple[str, ...] = ("left", "right")
    seeds: tuple[int, ...] = tuple(range(DEFAULT_SEEDS))
    apple_jitter: float = APPLE_JITTER
    queries: int = 1
    steps_per_query: int = STEPS_PER_QUERY
    n_boot: int = 1000
    boot_seed: int = 0

    def __post_init__(self) -> None:
        if not self.joints or not self.deltas or not self.locations or not self.seeds:
            raise InputError("sensitivity needs at least one joint, δ, apple location and seed")
        if not all(math.isfinite(d) and 0 < d <= math.radians(MAX_DELTA_DEG) for d in self.deltas):
            given = ", ".join(f"{math.degrees(d):g}" for d in self.deltas)
            raise InputError(f"--delta {given}: every δ must be a number of degrees in (0, {MAX_DELTA_DEG:g}]; "
                             "a larger step leaves the joints' ranges and the derivative's linear regime")
        if len(set(self.locations)) != len(self.locations) or len(set(self.deltas)) != len(self.deltas):
            raise InputError("--locations and --delta: each value once (a repeat would count its samples twice)")
        if self.queries < 1:
            raise InputError(f"queries must be at least 1, got {self.queries}")
        location_codes(np.array(self.locations))  # raises naming an unknown location

    def as_json(self) -> dict:
        return {"joints": [JOINT_NAMES[j] for j in self.joints], "deltas_rad": list(self.deltas),
                "deltas_deg": [math.degrees(d) for d in self.deltas], "locations": list(self.locations),
                "seeds": list(self.seeds), "apple_jitter": self.apple_jitter, "queries": self.queries,
                "steps_per_query": self.steps_per_query, "n_boot": self.n_boot, "boot_seed": self.boot_seed}


@dataclass(frozen=True)
class Probe:
    """One start pose measured: q0 (``joint`` None) or q0 + sign·δ·e_joint."""

    joint: int | None
    sign: int
    delta: float
    values: np.ndarray


@dataclass(frozen=True)
class JointSensitivity:
    """∂X/∂q_j at one δ, per radian, for X in :data:`QUANTITIES`, with 95 % bootstrap intervals.

    ``method`` is ``central``, ``forward``, ``backward`` or ``none`` (both sides infeasible; ``reason`` says why).
    """

    joint: int
    delta: float
    method: str
    derivative: dict[str, float]
    ci95: dict[str, tuple[float, float]]
    reason: str = ""

    @property
    def name(self) -> str:
        return JOINT_NAMES[self.joint]

    def as_json(self) -> dict:
        out = {"joint": self.name, "short": short_name(self.joint), "index": self.joint, "method": self.method}
        for q in QUANTITIES:
            key = "dH" if q == "h" else "d" + {"h_prior": "H_prior", "h_target": "H_target"}[q]
            out[key] = _number(self.derivative.get(q))
            out[f"{key}_ci95"] = [_number(v) for v in self.ci95[q]] if q in self.ci95 else None
        if self.reason:
            out["reason"] = self.reason
        return out


@dataclass(frozen=True)
class SensitivityResult:
    """What :func:`measure_sensitivity` found at one base pose."""

    pose: str
    pose_values: np.ndarray
    policy: str
    settings: SensitivitySettings
    base: dict[str, float]
    by_delta: tuple[tuple[JointSensitivity, ...], ...]
    probes: tuple[dict, ...]
    n_queries: int
    seconds: float
    cameras: tuple[str, ...] = ()
    image_size: tuple[int, int] = (0, 0)

    def ranked(self, delta_index: int = 0) -> list[JointSensitivity]:
        """The joints at one δ by |∂H/∂q_j|, largest first; joints without a derivative last."""
        def key(js: JointSensitivity):
            d = js.derivative.get("h", math.nan)
            return (0, -abs(d), js.joint) if math.isfinite(d) else (1, 0.0, js.joint)

        return sorted(self.by_delta[delta_index], key=key)

    def summary_json(self) -> dict:
        """The ``--json`` document: pose, policy, and the joints ranked by |dH| with their intervals."""
        return {"pose": self.pose, "policy": self.policy,
                "joints": [{"joint": js.name, "index": js.joint, "dH": _number(js.derivative.get("h")),
                            "ci95": [_number(v) for v in js.ci95.get("h", (math.nan, math.nan))]}
                           for js in self.ranked()]}

    def as_json(self) -> dict:
        return {"schema": SCHEMA, "pose": self.pose, "pose_values": [float(v) for v in self.pose_values],
                "policy": self.policy, "settings": self.settings.as_json(), "cameras": list(self.cameras),
                "image_size": list(self.image_size), "base": {k: _number(v) for k, v in self.base.items()},
                "n_queries": self.n_queries, "seconds": self.seconds,
                "ranking": [js.name for js in self.ranked()],
                "by_delta": [{"delta_rad": d, "joints": [js.as_json() for js in self.ranked(i)]}
                             for i, d in enumerate(self.settings.deltas)],
                "probes": list(self.probes)}

    def top_joints(self, k: int = 2) -> list[int]:
        return [js.joint for js in self.ranked()[:k] if math.isfinite(js.derivative.get("h", math.nan))]


def plan_probes(base: np.ndarray, settings: SensitivitySettings, problems: Feasibility) -> tuple[list[Probe], dict]:
    """The feasible probe poses (q0 first) and, per refused (joint, sign, δ), why it was refused."""
    base = np.asarray(base, dtype=float)
    base_problems = problems(base)
    if base_problems:
        raise InputError("the base pose is infeasible: " + "; ".join(base_problems))
    probes, refused = [Probe(None, 0, 0.0, base)], {}
    for delta in settings.deltas:
        for joint in settings.joints:
            for sign in (+1, -1):
                values = base.copy()
                values[joint] += sign * delta
                why = problems(values)
                if why:
                    refused[(joint, sign, delta)] = "; ".join(why)
                else:
                    probes.append(Probe(joint, sign, delta, values))
    return probes, refused


def sample_steps(env, policy: Policy, values: np.ndarray, location: str, seed: int,
                 settings: SensitivitySettings) -> tuple[np.ndarray, np.ndarray]:
    """(q, a) rows of one sample: the closed-loop prefix's executed steps, then the scored chunk at fixed q."""
    observation, _ = env.reset(seed=seed, options={"pose": values, "apple_location": location})
    reset_policy(policy, seed)
    qs, actions = [], []
    for query in range(settings.queries):
        chunk = np.atleast_2d(np.asarray(policy.act({**observation, "task": env.task}), dtype=np.float64))
        if chunk.shape[1] != DOF or not np.all(np.isfinite(chunk)):
            raise ValueError(f"the policy returned an unusable chunk of shape {chunk.shape} (finite (k, {DOF}) "
                             f"needed) at a probe pose with the apple {location}, seed {seed}")
        chunk = env.embodiment.clip(chunk)
        if query == settings.queries - 1:
            qs += [observation["agent_pos"]] * len(chunk)
            actions += list(chunk)
            break
        for action in chunk[: settings.steps_per_query]:
            qs.append(env.joint_positions)
            actions.append(action)
            observation, *_ = env.step(action)
    # float32 like the rollout store, so that a policy echoing the (float32) state commands Δa = 0 exactly
    return np.asarray(qs, dtype=np.float32), np.asarray(actions, dtype=np.float32)


def measure_sensitivity(env, policy: Policy, pose: str, base: np.ndarray, policy_name: str,
                        settings: SensitivitySettings, problems: Feasibility,
                        on_query: Callable[[int, int], None] | None = None) -> SensitivityResult:
    """Query ``policy`` at every feasible probe pose × location × seed in ``env`` and differentiate H."""
    started = time.perf_counter()
    probes, refused = plan_probes(base, settings, problems)
    total = len(probes) * len(settings.locations) * len(settings.seeds)
    qs, actions = [], []
    for probe in probes:
        for location in settings.locations:
            for seed in settings.seeds:
                q, a = sample_steps(env, policy, probe.values, location, seed, settings)
                qs.append(q)
                actions.append(a)
                if on_query:
                    on_query(len(qs), total)
    steps = RaggedSteps.from_episodes(qs, actions)
    window = DecisionWindow(T=int(steps.lengths.max()))
    scores = score_episodes(steps, pooled_scale(steps, window), window)
    h = scores.h.reshape(len(probes), len(settings.locations), len(settings.seeds))
    replicates = _quantity_replicates(h, settings)
    by_delta = tuple(tuple(_joint(replicates, probes, refused, joint, delta) for joint in settings.joints)
                     for delta in settings.deltas)
    probe_rows = tuple({"joint": None if p.joint is None else JOINT_NAMES[p.joint], "sign": p.sign,
                        "delta_rad": p.delta, **{q: _number(replicates[q][0, i]) for q in QUANTITIES}}
                       for i, p in enumerate(probes))
    return SensitivityResult(
        pose=pose, pose_values=np.asarray(base, dtype=float), policy=policy_name, settings=settings,
        base={q: float(replicates[q][0, 0]) for q in QUANTITIES}, by_delta=by_delta, probes=probe_rows,
        n_queries=total * settings.queries, seconds=time.perf_counter() - started,
        cameras=tuple(getattr(env, "cameras", ())), image_size=tuple(getattr(env, "image_size", (0, 0))),
    )


def _quantity_replicates(h: np.ndarray, settings: SensitivitySettings) -> dict[str, np.ndarray]:
    """H, H_prior, H_target per probe, (1 + n_boot, n_probes): row 0 the estimate, then bootstrap replicates
    resampling the seeds within each location (one draw shared by every probe)."""
    _, n_locations, n_seeds = h.shape
    index = equal_strata_draws(settings.n_boot, n_locations, n_seeds, np.random.default_rng(settings.boot_seed))
    resampled = h[:, np.arange(n_locations)[None, :, None], index]  # (P, B+1, L, S)
    per_location = resampled.mean(axis=3)  # (P, B+1, L)
    mu = np.full((*per_location.shape[:2], len(APPLE_LOCATIONS)), np.nan)
    mu[..., location_codes(np.array(settings.locations))] = per_location
    return {"h": resampled.mean(axis=(2, 3)).T, "h_prior": h_prior(mu).T, "h_target": h_target(mu).T}


def _joint(replicates: dict[str, np.ndarray], probes: list[Probe], refused: dict, joint: int,
           delta: float) -> JointSensitivity:
    index = {(p.joint, p.sign): i for i, p in enumerate(probes) if p.joint is None or p.delta == delta}
    plus, minus = index.get((joint, +1)), index.get((joint, -1))
    if plus is not None and minus is not None:
        method, hi, lo, span = "central", plus, minus, 2 * delta
    elif plus is not None:
        method, hi, lo, span = "forward", plus, 0, delta
    elif minus is not None:
        method, hi, lo, span = "backward", 0, minus, delta
    else:
        reason = "; ".join(f"{'+' if s > 0 else '−'}δ: {refused[(joint, s, delta)]}" for s in (+1, -1))
        return JointSensitivity(joint, delta, "none", {}, {}, reason)
    reason = "; ".join(f"{'+' if s > 0 else '−'}δ refused: {refused[(joint, s, delta)]}"
                       for s in (+1, -1) if (joint, s, delta) in refused)
    derivative, ci95 = {}, {}
    for q in QUANTITIES:
        d = (replicates[q][:, hi] - replicates[q][:, lo]) / span
        derivative[q] = float(d[0])
        if math.isfinite(d[0]):
            lo_ci, hi_ci = percentile_interval(d[1:])
            ci95[q] = (float(lo_ci), float(hi_ci))
    return JointSensitivity(joint, delta, method, derivative, ci95, reason)


def swap_suggestion(result: SensitivityResult, poses_file: str, source: str | None, k: int = 2) -> str:
    """The ``handprior poses swap`` command that tests the top-k joints closed loop."""
    joints = ",".join(short_name(j) for j in result.top_joints(k))
    if not joints:
        return "none: no joint has a finite derivative (every probe was refused; see the result file's reasons)"
    return (f"handprior poses swap --base {result.pose} --source {source or 'SOURCE'} --joints {joints} "
            f"--control --poses {poses_file} --out swaps.json")


def _number(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def parse_joint_set(text: str) -> tuple[int, ...]:
    """``arms`` (the 14 arm joints), ``all`` (28) or comma-separated names (``R3,right_wrist_pitch_joint``)."""
    from handprior.embodiment import joint_index

    spec = text.strip().lower()
    if spec == "arms":
        return ARM_JOINTS
    if spec == "all":
        return tuple(range(DOF))
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise InputError("--joints: give arms, all, or joint names")
    return tuple(dict.fromkeys(joint_index(n) for n in names))
