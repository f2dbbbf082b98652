"""Run an evaluation into a rollout store: plan the grid, skip what is committed, run, commit, summarise.

Re-running the same evaluation on an existing ``RUN_DIR`` resumes it: episode ids are deterministic, committed
episodes are skipped and each finished episode is committed atomically (``handprior.evaluation.store``), so a
run killed at any point — even with ``kill -9`` — loses at most the episodes in flight and never duplicates one.
A resumed run must agree with the manifest on everything that changes results (settings, seed, the spec
and provenance of every policy and the values of every pose it shares with the earlier run); it may add
policies, poses, locations, conditions or episodes.

A resume trusts only what reads back (``handprior.evaluation.integrity``): damaged or orphaned files are moved
aside and their episodes run again. It also re-runs, by default, episodes that ended in a fault a retry may
cure (:data:`~handprior.evaluation.store.RETRIED_BY_DEFAULT`: a server that timed out or dropped the
connection); ``retry="failed"`` re-runs every episode that is not ``ok``, ``retry="none"`` keeps them all.
A re-run episode replaces the earlier one and records its ``attempt`` number.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import subprocess
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from handprior.errors import HandpriorError, InputError
from handprior import __version__
from handprior.evaluation.backends import BACKENDS, EPISODES, WorkerPool
from handprior.evaluation.grid import EpisodeTask, build_grid, check_episode_range
from handprior.interventions.pose_conditions import PoseIntervention
from handprior.evaluation.integrity import check_store
from handprior.evaluation.rollout import EpisodeResult, RolloutSettings
from handprior.evaluation.runner import run_plan
from handprior.evaluation import videos
from handprior.evaluation.store import (
    RolloutStore, episode_id, is_run_dir, manifest_numerics, read_episodes, read_manifest,
)
from handprior.evaluation.worker import WorkerContext
from handprior.numerics import INFERENCE_PRECISION, current_numerics
from handprior.policies.registry import PolicySpec
from handprior.vocabulary import APPLE_LOCATIONS, CAMERAS, NO_CONDITION, OK, RETRIED_BY_DEFAULT, WRIST_MASKS

MANIFEST_SCHEMA = "handprior.run/1"
RETRY_MODES = ("transient", "failed", "none")
"""Which committed non-ok episodes a resume runs again: those of :data:`RETRIED_BY_DEFAULT`, all, or none."""


class ManifestMismatch(HandpriorError, ValueError):
    """A resumed run disagrees with its RUN_DIR's manifest on something that changes results."""


@dataclass(frozen=True)
class EvaluationPlan:
    """Everything that defines an evaluation run.

    Attributes:
        policies: parsed ``--policy`` specs (unique names).
        poses: base poses, name → 28 values (radians).
        locations: apple locations.
        episodes: episodes per (policy, pose, location, condition).
        episode_start: index of the first of them (fresh, still paired episodes for a confirmation run).
        masks: ``none`` and/or wrist masks ``left``, ``right``, ``both``.
        interventions: counterfactual poses run as conditions of their base pose.
        seed: base seed of the episode seeds and of the execution order.
        settings: how each episode runs.
        pose_set_hash: identifies the pose file the poses came from.
    """

    policies: tuple[PolicySpec, ...]
    poses: dict[str, tuple[float, ...]]
    locations: tuple[str, ...]
    episodes: int
    episode_start: int = 0
    masks: tuple[str, ...] = ("none",)
    interventions: tuple[PoseIntervention, ...] = ()
    seed: int = 0
    settings: RolloutSettings = field(default_factory=RolloutSettings)
    pose_set_hash: str = ""

    def __post_init__(self) -> None:
        """Refuse unknown apple locations, conditions and cameras, naming the flag that gave them."""
        check_conditions(self.locations, self.masks, self.settings.cameras)
        check_episode_range(self.episode_start, self.episodes)

    def tasks(self) -> list[EpisodeTask]:
        return build_grid(
            [p.name for p in self.policies],
            self.poses,
            self.locations,
            self.episodes,
            self.masks,
            self.interventions,
            self.seed,
            self.episode_start,
        )


def check_conditions(locations: Sequence[str], masks: Sequence[str], cameras: Sequence[str]) -> None:
    """Refuse no or unknown apple locations, conditions or cameras, naming the flag: a command calls it before its
    work starts, the plan again when it is made."""
    for flag, what, values, known in (
        ("--locations", "apple location(s)", locations, APPLE_LOCATIONS),
        ("--mask", "condition(s)", masks, (NO_CONDITION, *WRIST_MASKS)),
        ("--cameras", "camera(s)", cameras, CAMERAS),
    ):
        bad = [v for v in values if v not in known]
        if bad or not values:
            raise InputError(f"{flag}: {'unknown ' + what + ' ' + ', '.join(bad) if bad else 'no ' + what} "
                             f"(use {', '.join(known)})")


@dataclass
class EvaluationSummary:
    """Counts of a finished (or resumed) run."""

    planned: int = 0
    skipped: int = 0
    ran: int = 0
    retried: Counter = field(default_factory=Counter)
    """status of the earlier attempt → how many such episodes this call re-ran."""
    damaged: dict[str, str] = field(default_factory=dict)
    """id → problem of committed episodes whose files did not read back (moved aside, run again)."""
    orphaned: int = 0
    moved_to: Path | None = None
    status: Counter = field(default_factory=Counter)
    success: dict[str, list[int]] = field(default_factory=lambda: defaultdict(lambda: [0, 0]))


def check_run_options(out: Path, backend: str, workers: int, retry_failed: bool, no_retry: bool,
                      envs_per_worker: int = 1) -> None:
    """Refuse run options that cannot work, naming the flag: before any worker starts or the store is opened."""
    if workers < 0:
        raise InputError(f"--workers must be 0 (one per CPU core) or more, got {workers}")
    if envs_per_worker < 1 or (envs_per_worker > 1 and backend != "local"):
        raise InputError(f"--envs-per-worker must be 1 or more (more than 1 on the local backend only), "
                         f"got {envs_per_worker}")
    if retry_failed and no_retry:
        raise InputError("--retry-failed and --no-retry contradict each other; give one")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: is a file, not a RUN_DIR")
    if backend not in BACKENDS:
        raise InputError(f"--backend: unknown backend {backend!r} (use {', '.join(BACKENDS)})")


def check_resumes(plan: EvaluationPlan, out: str | Path) -> None:
    """Raise :class:`ManifestMismatch` now if ``out`` holds a run that ``plan`` cannot resume, so that a command
    refuses before it writes anything (a sweep its poses.json, say)."""
    if is_run_dir(out):
        _merged_manifest(read_manifest(out), plan)


def task_id(task: EpisodeTask) -> str:
    return episode_id(task.policy, task.pose, task.apple_location, task.condition, task.episode_index)


def run_evaluation(
    plan: EvaluationPlan,
    out: str | Path,
    backend: str = "local",
    workers: int = 1,
    ray_address: str | None = None,
    on_start: Callable[[EvaluationSummary, int], None] | None = None,
    on_result: Callable[[EpisodeTask, EpisodeResult, EvaluationSummary], None] | None = None,
    retry: str = "transient",
    pool: WorkerPool | None = None,
    recording: videos.Recording | None = None,
) -> EvaluationSummary:
    """Run ``plan`` into ``out`` (resuming it) and return the summary of what this call ran.

    ``on_start(summary, pending)`` is called once the store is checked and the episodes to run are known.
    ``pool``: workers started ahead for the local backend (with this plan's settings and policies); the
    caller closes it (started with the same ``recording``). ``recording`` keeps rollout videos
    (:mod:`handprior.evaluation.videos`; ``eval`` passes :class:`handprior.rollout_video.RolloutVideo`).
    """
    if retry not in RETRY_MODES:
        raise InputError(f"unknown retry mode {retry!r}: expected one of {', '.join(RETRY_MODES)}")
    tasks = plan.tasks()
    summary = EvaluationSummary(planned=len(tasks))
    with RolloutStore(out) as store:
        manifest = _merged_manifest(store.read_manifest(), plan)
        store.write_manifest(manifest)
        sink = _StoreSink(store, manifest, summary, retry, on_start, on_result)
        context = worker_context(plan.settings, plan.policies, recording)
        run_plan(sink, tasks, context, EPISODES, backend, workers, ray_address, pool)
        if recording is not None:
            videos.prune_videos(out, read_episodes(out).to_pylist(), recording.per_cell)
    return summary


class _StoreSink:
    """The rollout store as the runner's sink: it runs what is not committed (or is to be retried) and commits
    each episode with its attempt number, its video and the policy's reported provenance."""

    def __init__(self, store: RolloutStore, manifest: dict, summary: EvaluationSummary, retry: str,
                 on_start: Callable | None, on_result: Callable | None) -> None:
        self.store, self.manifest, self.summary, self.retry = store, manifest, summary, retry
        self.on_start, self.on_result = on_start, on_result
        self.attempts: dict[str, int] = {}

    def pending(self, tasks: Sequence[EpisodeTask]) -> list[EpisodeTask]:
        """Checks the tasks' episodes in the store (moving damaged files, and any orphans, aside); the tasks not
        committed, or committed with a status that ``retry`` runs again."""
        summary = self.summary
        check = check_store(self.store.root, repair=True, episodes={task_id(task) for task in tasks})
        summary.damaged, summary.orphaned, summary.moved_to = check.damaged, len(check.orphaned), check.moved_to
        self.attempts = check.attempts
        pending = []
        for task in tasks:
            status = check.valid.get(task_id(task))
            if status is None or _retried(status, self.retry):
                pending.append(task)
                if status is not None:
                    summary.retried[status] += 1
        summary.skipped = len(tasks) - len(pending)
        if self.on_start:
            self.on_start(summary, len(pending))
        return pending

    def commit(self, task: EpisodeTask, result: EpisodeResult) -> None:
        if _record_provenance(self.manifest, task.policy, result.extra.get("provenance")):
            self.store.write_manifest(self.manifest)
        videos.commit_video(self.store.root, task_id(task), result.extra)
        result.row["attempt"] = self.attempts.get(task_id(task), 0) + 1
        self.store.commit_episode(result.row, result.steps, result.reps)
        summary = self.summary
        summary.ran += 1
        summary.status[result.row["status"]] += 1
        if result.row["status"] == OK:
            tally = summary.success[task.policy]
            tally[0] += bool(result.row.get("success"))
            tally[1] += 1
        if self.on_result:
            self.on_result(task, result, summary)


def worker_context(settings: RolloutSettings, policies: Sequence[PolicySpec],
                   recording: videos.Recording | None = None, envs_per_worker: int = 1) -> WorkerContext:
    """What every worker of a run gets: the settings, the policies by name, the video recording, if any, and
    how many episodes a pool worker steps side by side."""
    return WorkerContext(settings=settings, policies={p.name: p for p in policies}, recording=recording,
                         envs_per_worker=envs_per_worker)


def _retried(status: str, retry: str) -> bool:
    if status == OK or retry == "none":
        return False
    return retry == "failed" or status in RETRIED_BY_DEFAULT


def _record_provenance(manifest: dict, policy: str, reported: dict | None) -> bool:
    """Put what a policy reported about itself (its ``provenance()``) into the manifest under the policy's
    ``model``; True if the manifest changed. A different report than the one recorded is refused: the same
    address or spec now serves another model."""
    if reported is None:
        return False
    entry = manifest["policies"][policy]
    recorded = entry.get("model")
    if recorded is None:
        entry["model"] = reported
        return True
    if _comparable(recorded) != _comparable(reported):
        raise ManifestMismatch(
            f"manifest.json: policy {policy!r} was run with {_describe(recorded)}, but now reports "
            f"{_describe(reported)}; use a new --out (or another policy name) for a different model"
        )
    return False


def policy_provenance(spec: PolicySpec) -> dict:
    """What identifies a policy without loading it: the spec, and a checkpoint's content hash."""
    info: dict = {"spec": str(spec), "kind": spec.kind}
    if spec.kind == "builtin":
        root = Path(spec.target)
        digest = hashlib.sha256()
        files = sorted(p for p in root.glob("*") if p.is_file() and p.suffix in (".safetensors", ".json"))
        for path in files:
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
        info["checkpoint"] = str(root.resolve())
        info["checkpoint_sha256"] = digest.hexdigest() if files else None
    elif spec.kind == "groot":
        info["server"] = spec.target
    return info


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _merged_manifest(previous: dict, plan: EvaluationPlan) -> dict:
    """The manifest of ``plan``, merged with an earlier run's; refuses changes that would alter results."""
    settings = plan.settings.as_dict()
    policies = {p.name: policy_provenance(p) for p in plan.policies}
    poses = {name: list(values) for name, values in plan.poses.items()}
    interventions = {iv.name: {"base": iv.base, "values": list(iv.values)} for iv in plan.interventions}
    if previous:
        where = "manifest.json"
        if previous.get("schema") != MANIFEST_SCHEMA or not isinstance(previous.get("policies", {}), dict):
            raise ManifestMismatch(
                f"{where}: not a {MANIFEST_SCHEMA} manifest (field 'schema' is {previous.get('schema')!r}); "
                "this directory was not written by handprior eval: use a new --out"
            )
        for key, now, old in (
            ("settings", _result_settings(settings), _result_settings(previous.get("settings"))),
            ("seed", plan.seed, previous.get("seed")),
        ):
            if old != now:
                raise ManifestMismatch(
                    f"{where}: field {key!r} was {json.dumps(old)}, this run has {json.dumps(now)}; "
                    "use a new --out or the same parameters to resume"
                )
        for table, now in (("policies", policies), ("poses", poses), ("interventions", interventions)):
            for name, value in now.items():
                old = previous.get(table, {}).get(name)
                if old is not None and _comparable(_without_model(old)) != _comparable(value):
                    raise ManifestMismatch(
                        f"{where}: {table[:-1]} {name!r} was {_describe(old)}, this run has {_describe(value)}; "
                        "use a new --out or another name"
                    )
        policies = {**previous.get("policies", {}), **_keep_models(policies, previous.get("policies", {}))}
        poses = {**previous.get("poses", {}), **poses}
        interventions = {**previous.get("interventions", {}), **interventions}
    return {
        "schema": MANIFEST_SCHEMA,
        "created": previous.get("created") or datetime.datetime.now(datetime.timezone.utc).isoformat(),
        "package_version": __version__,
        "git_commit": _git_commit(),
        "seed": plan.seed,
        "settings": settings,
        "policies": policies,
        "poses": poses,
        "pose_set_hash": plan.pose_set_hash,
        "interventions": interventions,
        "locations": sorted(set(previous.get("locations", [])) | set(plan.locations)),
        "masks": sorted(set(previous.get("masks", [])) | set(plan.masks)),
        "episodes": max(previous.get("episodes", 0), plan.episode_start + plan.episodes),
        # the eval's own process: the precision of a built-in policy's queries (a GR00T server's is its own)
        **manifest_numerics(previous, current_numerics(
            INFERENCE_PRECISION if any(p.kind == "builtin" for p in plan.policies) else None)),
    }


def _without_model(entry):
    return {k: v for k, v in entry.items() if k != "model"} if isinstance(entry, dict) else entry


def _keep_models(policies: dict, previous: dict) -> dict:
    """This run's policy entries, keeping the ``model`` an earlier run recorded for the same policy."""
    kept = {}
    for name, entry in policies.items():
        model = previous.get(name, {}).get("model") if isinstance(previous.get(name), dict) else None
        kept[name] = {**entry, "model": model} if model is not None else entry
    return kept


def _describe(value) -> str:
    """A policy entry, a policy's self-description or a pose, short enough for an error message."""
    if isinstance(value, dict):
        digest = value.get("checkpoint_sha256") or value.get("modality_config_sha256")
        shown = value.get("spec") or json.dumps(
            {k: v for k, v in value.items() if k not in ("modality_config", "modality_config_sha256")}, sort_keys=True
        )
        return f"{shown}" + (f" (sha256 {digest[:16]})" if digest else "")
    text = json.dumps(value)
    return text if len(text) < 200 else text[:200] + "…"


def _result_settings(settings: dict | None) -> dict | None:
    """The settings that change episode results: all but ``representations``, which only adds what is stored, and
    ``end_impossible``, which ends episodes early with the labels they would have had at their last step."""
    if settings is None:
        return None
    return {k: v for k, v in settings.items() if k not in ("representations", "end_impossible")}


def _comparable(value: dict | list) -> str:
    if isinstance(value, dict):
        value = {k: v for k, v in value.items() if k != "checkpoint"}
    return json.dumps(value, sort_keys=True)
