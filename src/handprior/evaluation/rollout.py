"""One closed-loop episode of any policy in the PickApple env, with faults turned into recorded outcomes.

The runner queries the policy every ``steps_per_query`` control steps (the env renders only then) and executes
that many rows of the returned chunk. A policy that returns a non-finite target in the rows to execute
(``nan_action``), a chunk of the wrong shape (``bad_shape``), raises (``policy_error``), loses its server
(``connection_lost``) or takes longer than ``query_timeout_s`` (``timeout``) ends its episode with that status
and the reason; an infeasible start pose is ``infeasible_pose``. Nothing here raises for a policy's fault.

A worker may step several episodes side by side (``eval --envs-per-worker K``): each is an :class:`Episode`
with its own env and policy instance, and :func:`step_episodes` sends one batched query per policy and control
round for all of them (:func:`query_batch`). An episode's result does not depend on its companions: it equals
the same episode run alone, row for row and step for step (as long as the policy's batch method returns what
``act`` would).

The query timeout is enforced twice: here by ``SIGALRM`` raising an exception a policy's ``except Exception``
cannot catch, and from outside the worker process by the process pool (``handprior.evaluation.backends``),
which kills a worker whose announced query deadline has passed — a policy stuck in native code or swallowing
every exception cannot outlast it.

For baseline episodes of policies that expose ``representations()``, every query is also run open loop on
the same observation with the wrist images zero-filled (left, right, both); the full and masked
representations are returned for the ``reps`` table.
"""

from __future__ import annotations

import inspect
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from handprior import CONTROL_HZ, IMAGE_SIZE, MAX_EPISODE_STEPS
from handprior.errors import InputError
from handprior.embodiment import DOF
from handprior.evaluation.grid import EpisodeTask
from handprior.interventions.wrist_mask import WristMask, mask_observation
from handprior import STEPS_PER_QUERY
from handprior.policies.errors import PolicyTimeout
from handprior.sim.layout import APPLE_JITTER
from handprior.vocabulary import CAMERAS, INFEASIBLE_POSE, NO_CONDITION, NO_MASK, OK, WRIST_CAMERAS, WRIST_MASKS


@dataclass(frozen=True)
class RolloutSettings:
    """How episodes are run; identical for every episode of a run (stored in the manifest).

    Attributes:
        steps_per_query: control steps executed from each action chunk (the chunk must have at least this many).
        max_steps: episode length limit in control steps (at :data:`~handprior.CONTROL_HZ`).
        cameras: cameras rendered for the policy.
        image_size: (height, width) of every image, pixels.
        apple_jitter: uniform ± jitter of the apple's x and y, metres (drawn from the episode's seed).
        query_timeout_s: wall-clock limit of one policy query, seconds (a positive finite number).
        representations: run the open-loop wrist-masked pass on baseline episodes when the policy exposes
            ``representations()``.
        end_impossible: end an episode once its success has become impossible and no label can change any more
            (:attr:`~handprior.sim.labels.Labeller.settled`); its row records the reason (``early_end``) and the
            ``steps_saved``. Its labels are those of the full-length episode, so a run may mix both.
    """

    steps_per_query: int = STEPS_PER_QUERY
    max_steps: int = MAX_EPISODE_STEPS
    cameras: tuple[str, ...] = CAMERAS
    image_size: tuple[int, int] = IMAGE_SIZE
    apple_jitter: float = APPLE_JITTER
    query_timeout_s: float = 60.0
    representations: bool = True
    end_impossible: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.query_timeout_s, (int, float)) and 0 < self.query_timeout_s < float("inf")):
            raise InputError(f"--query-timeout must be a positive number of seconds, got {self.query_timeout_s!r}")

    def as_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


@dataclass
class EpisodeResult:
    """What one episode produced: the episodes-table row, the steps and optional representation rows."""

    row: dict[str, Any]
    steps: dict[str, np.ndarray]
    reps: dict[str, list] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


Announce = Callable[[float], None]
"""Tells the process pool the ``time.monotonic()`` by which the current query must return (0: none running)."""


class _QueryTimeout(BaseException):
    """Raised by the alarm; a ``BaseException`` so that a policy's ``except Exception`` cannot swallow it."""


@contextmanager
def _deadline(seconds: float, announce: Announce | None) -> Iterator[None]:
    """Announce the query's deadline to whoever watches this process from outside, and raise
    :class:`_QueryTimeout` here once it has passed."""
    if announce is not None:
        announce(time.monotonic() + seconds)
    try:
        with _alarm(seconds):
            yield
    finally:
        if announce is not None:
            announce(0.0)


@contextmanager
def _alarm(seconds: float) -> Iterator[None]:
    """Raise :class:`_QueryTimeout` in this thread after ``seconds`` (main thread only; elsewhere a no-op).

    SIGALRM interrupts Python code, sleeps and blocking calls that release the GIL; remote clients (GR00T)
    additionally apply their own socket timeouts.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(signum, frame):
        raise _QueryTimeout()

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


class _EpisodeFault(Exception):
    def __init__(self, status: str, reason: str):
        super().__init__(reason)
        self.status = status
        self.reason = reason


def query_timeout_reason(seconds: float) -> str:
    """The error of an episode whose policy query outlasted ``--query-timeout``."""
    return f"policy query did not return within the query timeout of {seconds:g} s"


def _call(ask: Callable[[], Any], settings: RolloutSettings, announce: Announce | None) -> Any:
    """Run one (possibly batched) policy query under the query deadline, turning its faults into
    :class:`_EpisodeFault`."""
    try:
        with _deadline(settings.query_timeout_s, announce):
            return ask()
    except _QueryTimeout:
        raise _EpisodeFault("timeout", query_timeout_reason(settings.query_timeout_s)) from None
    except PolicyTimeout as exc:  # the policy's own (e.g. a server's socket) timeout: its message says which
        raise _EpisodeFault("timeout", f"{type(exc).__name__}: {exc}") from None
    except ConnectionError as exc:
        raise _EpisodeFault("connection_lost", f"{type(exc).__name__}: {exc}") from None
    except Exception as exc:  # a user's policy may raise anything; the run must go on
        raise _EpisodeFault("policy_error", f"{type(exc).__name__}: {exc}") from None


def _validated(chunk, settings: RolloutSettings) -> np.ndarray:
    """The rows to execute of a chunk: an array of at least ``steps_per_query`` rows of 28 finite targets."""
    try:
        chunk = np.asarray(chunk, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise _EpisodeFault("bad_shape", f"action chunk is not numeric: {exc}") from None
    if chunk.ndim == 1 and chunk.shape[0] == DOF:
        chunk = chunk[None]
    k = settings.steps_per_query
    if chunk.ndim != 2 or chunk.shape[1] != DOF or chunk.shape[0] < k:
        raise _EpisodeFault("bad_shape", f"action chunk has shape {chunk.shape}, expected (≥{k}, {DOF})")
    executed = chunk[:k]
    if not np.all(np.isfinite(executed)):
        row, col = np.argwhere(~np.isfinite(executed))[0]
        raise _EpisodeFault("nan_action", f"non-finite target in row {row}, joint {col} of the action chunk")
    return executed


def _query_one(policy, observation, settings: RolloutSettings, announce: Announce | None):
    try:
        return _validated(_call(lambda: policy.act(observation), settings, announce), settings)
    except _EpisodeFault as fault:
        return fault


def query_batch(policies: Sequence, observations: Sequence, settings: RolloutSettings,
                announce: Announce | None = None) -> list:
    """One query for several episodes of the same policy (``policies[i]`` is episode i's instance, reset for
    it): one outcome per observation, the rows to execute or the fault that ends that episode.

    A policy class with a batch method (:class:`~handprior.policies.base.BatchPolicy`) answers all of them at
    once; others are asked one by one (each under its own deadline). A batched query that times out or loses
    its connection fails every episode in it (a transient fault, re-run on resume); one that raises anything
    else is asked again one by one, so that the fault lands on the episode whose observation caused it.
    """
    batch = getattr(type(policies[0]), "act_batch", None)
    if len(policies) == 1 or not callable(batch):
        return [_query_one(p, o, settings, announce) for p, o in zip(policies, observations)]
    try:
        chunks = _call(lambda: list(batch(policies, observations)), settings, announce)
    except _EpisodeFault as fault:
        if fault.status == "policy_error":
            return [_query_one(p, o, settings, announce) for p, o in zip(policies, observations)]
        return [fault] * len(policies)
    if len(chunks) != len(observations):
        fault = _EpisodeFault("bad_shape", f"act_batch returned {len(chunks)} chunks for {len(observations)} "
                                           "observations")
        return [fault] * len(policies)
    outcomes = []
    for chunk in chunks:
        try:
            outcomes.append(_validated(chunk, settings))
        except _EpisodeFault as fault:
            outcomes.append(fault)
    return outcomes


def _representation_rows(policy, observation, t: int, rows: dict[str, list]) -> None:
    """The representations of ``observation`` and of its wrist-masked copies, in one call to a policy's
    ``representations_many`` (always the same number of observations) or one ``representations`` call each."""
    masks = (NO_MASK, *WRIST_MASKS)
    observations = [observation] + [mask_observation(observation, m) for m in WRIST_MASKS]
    many = getattr(policy, "representations_many", None)
    values = many(observations) if callable(many) else [policy.representations(obs) for obs in observations]
    for mask, named in zip(masks, values, strict=True):
        for name, value in named.items():
            rows["t"].append(t)
            rows["mask"].append(mask)
            rows["name"].append(name)
            rows["values"].append(np.asarray(value, dtype=np.float32).ravel())


class Episode:
    """One episode in progress: its env (wrist-masked for a mask condition), its policy instance and its logs.

    Construction resets the env and the policy (an infeasible start pose or a failing reset ends the episode at
    once). Then, until :attr:`done`: :meth:`observation` gives the next query's observation, the caller queries
    the policy (:func:`query_batch`, possibly with other episodes), and :meth:`advance` executes the outcome.
    :meth:`result` is the finished episode. A ``recorder``
    (:class:`~handprior.evaluation.videos.EpisodeObserver`) sees every query's observation and step's info.
    """

    def __init__(self, task: EpisodeTask, policy, env, settings: RolloutSettings, recorder=None) -> None:
        self.task, self.policy, self.settings, self.recorder = task, policy, settings, recorder
        self.base_env = env
        self.env = WristMask(env, task.wrist_mask) if task.wrist_mask is not None else env
        self.started = time.perf_counter()
        self.policy_time = 0.0
        self.q_log: list[np.ndarray] = []
        self.a_log: list[np.ndarray] = []
        wants_reps = (
            settings.representations
            and task.condition == NO_CONDITION
            and callable(getattr(policy, "representations", None))
            and any(c in settings.cameras for c in WRIST_CAMERAS)
        )
        self.reps: dict[str, list] | None = {"t": [], "mask": [], "name": [], "values": []} if wants_reps else None
        self.status, self.error = OK, ""
        self.apple_start: list[float] | None = None
        self.early_end: str | None = None
        self.done = False
        # Imported here: the env has loaded mujoco already, and importing the runner (e.g. a collect
        # configuration for `poses build`) must not.
        from handprior.sim.feasibility import InfeasiblePoseError

        try:
            try:
                self._obs, reset_info = self.env.reset(seed=task.seed, options={
                    "pose": list(task.pose_values), "apple_location": task.apple_location,
                    "cameras": rendered_cameras(policy, settings.cameras, recorder is not None),
                })
                self.apple_start = [float(x) for x in reset_info["apple_position"]]
            except InfeasiblePoseError as exc:
                raise _EpisodeFault(INFEASIBLE_POSE, str(exc)) from None
            try:
                _reset_policy(policy, task.seed)
            except Exception as exc:
                raise _EpisodeFault("policy_error", f"reset failed: {type(exc).__name__}: {exc}") from None
        except _EpisodeFault as fault:
            self._end(fault)

    def observation(self) -> dict[str, Any]:
        """The observation of the next query, with the policy contract's instruction."""
        obs = {**self._obs, "task": self.base_env.task}
        if self.recorder is not None:
            self.recorder.observe(self.base_env.elapsed_steps, obs)
        return obs

    def advance(self, observation: dict[str, Any], outcome, query_time_s: float) -> None:
        """Execute a query's outcome for ``observation`` (its rows, or the fault that ends the episode);
        ``query_time_s`` is this episode's share of the query's wall time."""
        tick = time.perf_counter()
        try:
            if isinstance(outcome, _EpisodeFault):
                raise outcome
            if self.reps is not None:
                try:
                    _representation_rows(self.policy, observation, self.base_env.elapsed_steps, self.reps)
                except Exception as exc:
                    raise _EpisodeFault("policy_error", f"representations: {type(exc).__name__}: {exc}") from None
        except _EpisodeFault as fault:
            self._end(fault)
            return
        finally:
            self.policy_time += query_time_s + time.perf_counter() - tick
        for action in outcome:
            self.q_log.append(self.base_env.joint_positions)
            self.a_log.append(self.base_env.embodiment.clip(action))
            self._obs, _, terminated, truncated, info = self.env.step(action)
            if self.recorder is not None:
                self.recorder.step(info)
            self.early_end = info.get("early_end")
            if terminated or truncated or self.base_env.elapsed_steps >= self.settings.max_steps:
                self.done = True
                return

    def _end(self, fault: _EpisodeFault) -> None:
        self.status, self.error, self.done = fault.status, fault.reason, True

    def result(self) -> EpisodeResult:
        """The finished episode's row (with its label, unless the start pose was infeasible) and steps."""
        row = episode_row(self.task, self.status, self.error, len(self.q_log), self.apple_start,
                          time.perf_counter() - self.started, self.policy_time)
        if self.status != INFEASIBLE_POSE:
            label = self.base_env.episode_label()
            row.update(
                success=bool(label.success),
                stage=label.stage,
                hand=label.hand,
                wrong_hand=bool(label.wrong_hand),
                bimanual_indecision=bool(label.bimanual_indecision),
                hand_mode=label.hand_mode,
                early_end=self.early_end,
                steps_saved=self.settings.max_steps - len(self.q_log) if self.early_end else 0,
            )
        empty = np.zeros((0, DOF), dtype=np.float32)
        steps = {
            "q": np.asarray(self.q_log, dtype=np.float32) if self.q_log else empty,
            "a": np.asarray(self.a_log, dtype=np.float32) if self.a_log else empty,
        }
        reps = self.reps if self.reps and self.reps["t"] else None
        return EpisodeResult(row=row, steps=steps, reps=reps)


def step_episodes(episodes: Sequence[Episode], settings: RolloutSettings, announce: Announce | None = None) -> None:
    """One control round: every running episode queries its policy — one batched query per policy
    (:func:`query_batch`) — and executes the returned rows (``steps_per_query`` control steps)."""
    by_policy: dict[str, list[Episode]] = {}
    for episode in episodes:
        if not episode.done:
            by_policy.setdefault(episode.task.policy, []).append(episode)
    for group in by_policy.values():
        tick = time.perf_counter()
        observations = [episode.observation() for episode in group]
        outcomes = query_batch([episode.policy for episode in group], observations, settings, announce)
        share = (time.perf_counter() - tick) / len(group)
        for episode, observation, outcome in zip(group, observations, outcomes):
            episode.advance(observation, outcome, share)


def rendered_cameras(policy, cameras: tuple[str, ...], recording: bool) -> tuple[str, ...]:
    """The run's ``cameras`` the episode renders: those the policy declares it reads (its ``cameras``), all of them
    for a policy that declares none or when the episode may be recorded (its video shows every camera)."""
    wanted = getattr(policy, "cameras", None)
    if recording or wanted is None:
        return cameras
    return tuple(c for c in cameras if c in wanted)


def run_episode(
    task: EpisodeTask, policy, env, settings: RolloutSettings, announce: Announce | None = None, recorder=None
) -> EpisodeResult:
    """Run ``task`` with ``policy`` in ``env`` (a :class:`~handprior.sim.env.PickAppleEnv` whose
    ``render_every`` equals ``settings.steps_per_query``) alone; ``announce`` receives each query's deadline; a
    ``recorder`` (:class:`~handprior.evaluation.videos.EpisodeObserver`) sees every query's observation and
    step's info."""
    episode = Episode(task, policy, env, settings, recorder)
    while not episode.done:
        step_episodes([episode], settings, announce)
    return episode.result()


def episode_row(
    task: EpisodeTask,
    status: str,
    error: str = "",
    n_steps: int = 0,
    apple_position: list[float] | None = None,
    wall_time_s: float = 0.0,
    policy_time_s: float = 0.0,
) -> dict[str, Any]:
    """The episodes-table fields of ``task`` that do not come from the episode label."""
    return {
        "policy": task.policy,
        "pose": task.pose,
        "pose_values": list(task.pose_values),
        "apple_location": task.apple_location,
        "condition": task.condition,
        "full_observation": task.wrist_mask is None,
        "episode_index": task.episode_index,
        "seed": task.seed,
        "apple_position": apple_position,
        "status": status,
        "error": error,
        "n_steps": n_steps,
        "control_hz": CONTROL_HZ,
        "wall_time_s": wall_time_s,
        "policy_time_s": policy_time_s,
    }


def failed_before_start(task: EpisodeTask, status: str, reason: str) -> EpisodeResult:
    """The result of an episode that could not start (e.g. its policy could not be built)."""
    empty = np.zeros((0, DOF), dtype=np.float32)
    return EpisodeResult(row=episode_row(task, status, reason), steps={"q": empty, "a": empty})


def _reset_policy(policy, seed: int) -> None:
    if "seed" in inspect.signature(policy.reset).parameters:
        policy.reset(seed=seed)
    else:  # a policy written against a contract without the seed
        policy.reset()
