"""Run an evaluation into a rollout store: plan the grid, skip what is committed, run, commit, summarise.

Re-running the same evaluation on an existing ``RUN_DIR`` resumes it: episode ids are deterministic, committed
episodes are skipped and each finished episode is committed atomically (``handprior.evaluation.store``), so a
run killed at any point — even with ``kill -9`` — loses at most the episodes in flight and never duplicates one.
A resumed run must agree with the manifest on everything that changes results (settings, seed, and the spec
of every policy and the values of every pose it shares with the earlier run); it may add policies, poses,
locations, conditions or episodes.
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

from handprior import __version__
from handprior.evaluation.backends import run_tasks
from handprior.evaluation.grid import EpisodeTask, PoseIntervention, build_grid
from handprior.evaluation.rollout import EpisodeResult, RolloutSettings
from handprior.evaluation import videos
from handprior.evaluation.store import RolloutStore, episode_id, read_episodes
from handprior.evaluation.worker import WorkerContext
from handprior.policies.registry import PolicySpec

MANIFEST_SCHEMA = "handprior.run/1"


class ManifestMismatch(ValueError):
    """A resumed run disagrees with its RUN_DIR's manifest on something that changes results."""


@dataclass(frozen=True)
class EvaluationPlan:
    """Everything that defines an evaluation run.

    Attributes:
        policies: parsed ``--policy`` specs (unique names).
        poses: base poses, name → 28 values (radians).
        locations: apple locations.
        episodes: episodes per (policy, pose, location, condition).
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
    masks: tuple[str, ...] = ("none",)
    interventions: tuple[PoseIntervention, ...] = ()
    seed: int = 0
    settings: RolloutSettings = field(default_factory=RolloutSettings)
    pose_set_hash: str = ""

    def tasks(self) -> list[EpisodeTask]:
        return build_grid(
            [p.name for p in self.policies],
            self.poses,
            self.locations,
            self.episodes,
            self.masks,
            self.interventions,
            self.seed,
        )


@dataclass
class EvaluationSummary:
    """Counts of a finished (or resumed) run."""

    planned: int = 0
    skipped: int = 0
    ran: int = 0
    status: Counter = field(default_factory=Counter)
    success: dict[str, list[int]] = field(default_factory=lambda: defaultdict(lambda: [0, 0]))


def task_id(task: EpisodeTask) -> str:
    return episode_id(task.policy, task.pose, task.apple_location, task.condition, task.episode_index)


def run_evaluation(
    plan: EvaluationPlan,
    out: str | Path,
    backend: str = "local",
    workers: int = 1,
    ray_address: str | None = None,
    on_start: Callable[[int, int], None] | None = None,
    on_result: Callable[[EpisodeTask, EpisodeResult, EvaluationSummary], None] | None = None,
    *,
    recording: videos.Recording | None = None,
) -> EvaluationSummary:
    """Run ``plan`` into ``out`` (resuming it) and return the summary of what this call ran; ``recording`` keeps
    rollout videos (:mod:`handprior.evaluation.videos`; ``eval`` passes :class:`handprior.rollout_video.RolloutVideo`)."""
    tasks = plan.tasks()
    summary = EvaluationSummary(planned=len(tasks))
    with RolloutStore(out) as store:
        store.write_manifest(_merged_manifest(store.read_manifest(), plan))
        committed = store.committed_ids()
        pending = [t for t in tasks if task_id(t) not in committed]
        summary.skipped = len(tasks) - len(pending)
        if on_start:
            on_start(len(pending), summary.skipped)
        context = WorkerContext(settings=plan.settings, policies={p.name: p for p in plan.policies},
                                recording=recording)
        for task, result in run_tasks(pending, context, backend, workers, ray_address):
            videos.commit_video(out, task_id(task), result.extra)
            store.commit_episode(result.row, result.steps, result.reps)
            summary.ran += 1
            summary.status[result.row["status"]] += 1
            if result.row["status"] == "ok":
                tally = summary.success[task.policy]
                tally[0] += bool(result.row.get("success"))
                tally[1] += 1
            if on_result:
                on_result(task, result, summary)
        if recording is not None:
            videos.prune_videos(out, read_episodes(out).to_pylist(), recording.per_cell)
    return summary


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
                if old is not None and _comparable(old) != _comparable(value):
                    raise ManifestMismatch(
                        f"{where}: {table[:-1]} {name!r} differs from the one this RUN_DIR was run with; "
                        "use a new --out or another name"
                    )
        policies = {**previous.get("policies", {}), **policies}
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
        "episodes": max(previous.get("episodes", 0), plan.episodes),
    }


def _result_settings(settings: dict | None) -> dict | None:
    """The settings that change episode results: all but ``representations``, which only adds what is stored."""
    if settings is None:
        return None
    return {k: v for k, v in settings.items() if k != "representations"}


def _comparable(value: dict | list) -> str:
    if isinstance(value, dict):
        value = {k: v for k, v in value.items() if k != "checkpoint"}
    return json.dumps(value, sort_keys=True)


def poses_from_names(names: Sequence[str], known: dict[str, Sequence[float]]) -> dict[str, tuple[float, ...]]:
    """The named poses (in the order given) as tuples; an unknown name raises ``KeyError`` naming it."""
    missing = [n for n in names if n not in known]
    if missing:
        raise KeyError(f"unknown pose(s) {', '.join(missing)}: the pose set has {', '.join(known)}")
    return {n: tuple(float(v) for v in known[n]) for n in names}
