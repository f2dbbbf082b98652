"""Readers of rollout stores (RUN_DIRs) and LeRobot datasets into the metrics' arrays: the one place that turns
runs and datasets into :class:`~handprior.metrics.cells.EpisodeLabels` and
:class:`~handprior.metrics.handprior_score.RaggedSteps`.

``handprior metrics``, ``handprior report`` and anything else that scores episodes read their PATHs with
:func:`load_sources`, so they see exactly the same episodes. σ is pooled over the learned policies' episodes
(:class:`~handprior.metrics.cells.SigmaPool`; :func:`reference_policies` names the others).
Progress and warnings go to callbacks the caller passes in (the CLI draws a progress bar); this module prints
nothing.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from handprior.data.lerobot import ACTION, STATE, LeRobotDataset, is_dataset_dir, open_dataset
from handprior.data.v21 import EPISODES, INFO, VIDEO_KEY_PREFIX
from handprior.evaluation.episode_record import EpisodeRecord
from handprior.errors import HandpriorError
from handprior.evaluation.store import StoreError, is_run_dir, read_episodes, read_manifest, read_steps
from handprior.metrics.cells import EpisodeLabels, MetricParams, MetricsResult, SigmaPool, compute_metrics
from handprior.metrics.handprior_score import RaggedSteps
from handprior.metrics.rates import contralateral_hand
from handprior.vocabulary import MIXTURE_FILE, NO_CONDITION, OK, WRIST_MASK_CONDITIONS

BUILTIN_PREFIX = "builtin:"
"""The spec prefix of a built-in checkpoint policy (``policies/registry.py``'s kind), as manifests record it."""
DATASET_POLICY = "dataset"
"""The policy of dataset episodes that do not name one."""
DATASET_EPISODE_FIELDS = ("pose", "apple_location")
"""Episode fields the metrics cannot do without (a dataset lacking them needs ``--episodes-meta``)."""


class SourceError(HandpriorError, ValueError):
    """A PATH that is neither a run nor a dataset, or whose content the metrics cannot use; names the file."""


@dataclass(frozen=True)
class RunRecords:
    """One PATH: its manifest (``{}`` when it has none) and the typed record of every committed episode
    (:class:`~handprior.evaluation.episode_record.EpisodeRecord`); both empty for a dataset."""

    path: Path
    is_run: bool
    manifest: dict
    episodes: list[EpisodeRecord]


@dataclass(frozen=True)
class Sources:
    """Episodes of one or more PATHs as arrays.

    Attributes:
        labels, steps: aligned per-episode labels and ragged steps (excluded episodes have no steps).
        control_hz: the common control rate, or ``None`` when the sources disagree.
        runs: manifest and episode rows of each PATH, in the order given (datasets: empty).
    """

    labels: EpisodeLabels
    steps: RaggedSteps
    control_hz: float | None
    runs: tuple[RunRecords, ...] = ()

    def metrics(self, window: str = MetricParams.DEFAULT_WINDOW, **params) -> MetricsResult:
        """The episodes scored over ``window`` (steps or seconds, converted at :attr:`control_hz`), σ pooled over
        their :meth:`sigma_pool`, as ``handprior metrics`` scores them with the same ``--window``."""
        params.setdefault("sigma_pool", self.sigma_pool())
        return compute_metrics(self.labels, self.steps, MetricParams.at_rate(self.control_hz, window, **params))

    def sigma_pool(self) -> SigmaPool:
        """The σ pool without a study: every policy but the manifests' references (:func:`reference_policies`)."""
        return SigmaPool(outside=reference_policies(run.manifest for run in self.runs))


REFERENCE_KINDS = ("scripted",)
"""Policy kinds (``policies.registry``) that are references, not a trained policy."""


def reference_policies(manifests) -> frozenset[str]:
    """The policies of the runs' manifests that are references, not trained policies: the scripted expert (kind
    ``scripted``). They are shown, but never enter the A-group's families nor the σ pool (a ``python:`` policy
    may be anyone's own trained policy, so it stays in)."""
    return frozenset(name for manifest in manifests for name, info in manifest.get("policies", {}).items()
                     if isinstance(info, dict) and info.get("kind") in REFERENCE_KINDS)


def load_sources(
    paths: list[Path],
    field_map: Mapping[str, str] | None = None,
    episodes_meta: Path | None = None,
    on_source: Callable[[Path], None] | None = None,
    warn: Callable[[str], None] | None = None,
) -> Sources:
    """Read RUN_DIRs and LeRobot datasets into one batch.

    Args:
        paths: RUN_DIRs and/or dataset directories.
        field_map, episodes_meta: for datasets, as :func:`handprior.data.lerobot.open_dataset`.
        on_source: called with each PATH before it is read (progress).
        warn: called with a message when the sources disagree on the control rate.

    Raises:
        SourceError / ValueError: naming the bad file, field or episode.
    """
    parts: list[tuple[EpisodeLabels, RaggedSteps, float | None, RunRecords]] = []
    for path in paths:
        if on_source is not None:
            on_source(path)
        if is_run_dir(path):
            parts.append(_load_run(path))
        elif is_dataset_dir(path):
            labels, steps, hz = _load_dataset(path, dict(field_map or {}), episodes_meta)
            parts.append((labels, steps, hz, RunRecords(path, False, {}, [])))
        else:
            raise SourceError(
                f"{path}: neither a RUN_DIR (manifest.json, episodes/) nor a LeRobot dataset (meta/info.json)"
            )
    rates = {hz for _, _, hz, _ in parts if hz is not None}
    if len(rates) > 1 and warn is not None:
        warn(f"the sources have different control rates ({sorted(rates)} Hz); control_hz is reported as null and "
             "T means different durations")
    return Sources(
        labels=EpisodeLabels.concatenate([part[0] for part in parts]),
        steps=RaggedSteps(
            q=np.concatenate([part[1].q for part in parts]),
            a=np.concatenate([part[1].a for part in parts]),
            lengths=np.concatenate([part[1].lengths for part in parts]),
        ),
        control_hz=rates.pop() if len(rates) == 1 else None,
        runs=tuple(part[3] for part in parts),
    )


def read_runs(paths: list[Path]) -> list[RunRecords]:
    """Manifest and episode rows of every PATH without reading any steps (datasets: empty)."""
    records = []
    for path in paths:
        if is_run_dir(path):
            rows = [EpisodeRecord(**row) for row in read_episodes(path).to_pylist()]
            records.append(RunRecords(path, True, read_manifest(path), rows))
        else:
            records.append(RunRecords(path, False, {}, []))
    return records


def _load_run(path: Path) -> tuple[EpisodeLabels, RaggedSteps, float | None, RunRecords]:
    try:
        episodes = read_episodes(path)
        table = episodes.to_pydict()
        ok = np.array([s == OK for s in table["status"]], dtype=bool)
        ids = np.array(table["episode_id"], dtype=object)
        q, a, ok_lengths = read_steps(path, list(ids[ok]))
    except StoreError as exc:
        raise SourceError(f"{exc}; `handprior runs check {path}` moves damaged files aside, and re-running the "
                          "same `handprior eval` runs those episodes again") from None
    if not len(ok):
        raise SourceError(f"{path}: the rollout store has no episodes yet; run `handprior eval --out {path}` first")
    unlabelled = [eid for eid, is_ok, success in zip(ids, ok, table["success"]) if is_ok and success is None]
    if unlabelled:
        raise SourceError(f"{path / 'episodes'}: episode {unlabelled[0]} (and {len(unlabelled) - 1} more) has status "
                          "ok but no success; its row is damaged: re-run the same `handprior eval` with "
                          "--retry-failed after moving it aside, or drop the RUN_DIR")
    finite = np.isfinite(q).all(axis=1) & np.isfinite(a).all(axis=1)
    if not finite.all():
        row = int(np.argmin(finite))
        episode = int(np.searchsorted(np.cumsum(ok_lengths), row, side="right"))
        eid = ids[ok][episode]
        raise SourceError(
            f"{path / 'steps' / (eid + '.parquet')}: episode {eid} has status ok but a NaN or infinite q/a at step "
            f"{row - (np.cumsum(ok_lengths) - ok_lengths)[episode]}"
        )
    lengths = np.zeros(len(ok), dtype=np.int64)
    lengths[ok] = ok_lengths
    labels = EpisodeLabels(
        policy=table["policy"],
        pose=table["pose"],
        condition=table["condition"],
        apple_location=table["apple_location"],
        episode_index=table["episode_index"],
        full_observation=table["full_observation"],
        ok=ok,
        success=_optional_flag(table["success"]),
        hand=[h or "" for h in table["hand"]],
        wrong_hand=_optional_flag(table["wrong_hand"]),
        bimanual_indecision=_optional_flag(table["bimanual_indecision"]),
    )
    rates = {hz for hz in table["control_hz"] if hz is not None}
    rows = [EpisodeRecord(**row) for row in episodes.to_pylist()]
    record = RunRecords(path, True, read_manifest(path), rows)
    return labels, RaggedSteps(q=q, a=a, lengths=lengths), rates.pop() if len(rates) == 1 else None, record


def missing_episode_fields(dataset: LeRobotDataset, fields=DATASET_EPISODE_FIELDS) -> str | None:
    """One message naming every field in ``fields`` that some episode lacks (with its episodes and the file it
    should have come from), or ``None`` when every episode has them all."""
    problems = []
    for name in fields:
        lacking = [e["episode_index"] for e in dataset.episodes if e.get(name) is None]
        if lacking:
            shown = ", ".join(map(str, lacking[:5])) + (f", … ({len(lacking)} episodes)" if len(lacking) > 5 else "")
            problems.append(f"'{name}' (episode {shown}; {dataset.field_source(lacking[0], name)})")
    if not problems:
        return None
    return (f"{dataset.root}: the episodes lack {len(problems)} field(s) the metrics need: {'; '.join(problems)}. "
            "Supply them with --episodes-meta FILE (CSV or JSONL keyed by episode_index)")


def _load_dataset(
    path: Path, field_map: dict[str, str], episodes_meta: Path | None
) -> tuple[EpisodeLabels, RaggedSteps, float | None]:
    dataset = open_dataset(path, field_map=field_map, episodes_meta=episodes_meta)
    problem = missing_episode_fields(dataset)
    if problem:
        raise SourceError(problem)
    frames = dataset.read_frames()
    episodes = dataset.episodes
    condition = [e.get("condition") or NO_CONDITION for e in episodes]
    location = [e["apple_location"] for e in episodes]
    hand = [e.get("hand") or "" for e in episodes]
    wrong_hand = np.array(
        [np.nan if e.get("wrong_hand") is None else float(e["wrong_hand"]) for e in episodes], dtype=np.float64
    )
    derived = contralateral_hand(np.array(hand, dtype=str), np.array(location, dtype=str))
    labels = EpisodeLabels(
        policy=[e.get("policy") or DATASET_POLICY for e in episodes],
        pose=[e["pose"] for e in episodes],
        condition=condition,
        apple_location=location,
        episode_index=[e["episode_index"] for e in episodes],
        full_observation=[c not in WRIST_MASK_CONDITIONS for c in condition],
        ok=np.ones(len(episodes), dtype=bool),
        success=_optional_flag([e.get("success") for e in episodes]),
        hand=hand,
        wrong_hand=np.where(np.isnan(wrong_hand), derived, wrong_hand),
        bimanual_indecision=_optional_flag([e.get("bimanual_indecision") for e in episodes]),
    )
    steps = RaggedSteps(q=frames[STATE], a=frames[ACTION], lengths=[e["length"] for e in episodes])
    return labels, steps, dataset.fps


def _optional_flag(values) -> np.ndarray:
    return np.array([np.nan if v is None else float(bool(v)) for v in values], dtype=np.float64)


# -- training provenance: checkpoints' mixtures and their datasets' metadata (the report's Tables I and II) --


@dataclass(frozen=True)
class DatasetFacts:
    """One training dataset as its metadata describes it."""

    path: str
    episodes: int | None
    frames: int | None
    fps: float | None
    cameras: tuple[str, ...]
    poses: tuple[str, ...]
    tasks: tuple[str, ...]
    note: str = ""


def policy_mixtures(runs) -> dict[str, dict | None]:
    """Policy name → its checkpoint's mixture (``None`` for a policy without one), over every run's manifest."""
    out: dict[str, dict | None] = {}
    for run in runs:
        for name, info in run.manifest.get("policies", {}).items():
            checkpoint = info.get("checkpoint") or _builtin_checkpoint(str(info.get("spec", "")))
            mixture_file = Path(checkpoint) / MIXTURE_FILE
            if not checkpoint or not mixture_file.is_file():
                out.setdefault(name, None)
                continue
            try:
                out[name] = json.loads(mixture_file.read_text())
            except ValueError:
                out.setdefault(name, None)
    return out


def _builtin_checkpoint(spec: str) -> str:
    """The checkpoint directory of a manifest's ``[NAME=]builtin:DIR[?options]`` spec (runs written before the
    manifest recorded ``checkpoint``), ``""`` for any other policy."""
    spec = spec.partition("=")[2] or spec
    return spec[len(BUILTIN_PREFIX):].split("?")[0] if spec.startswith(BUILTIN_PREFIX) else ""


def dataset_facts(path: str) -> DatasetFacts:
    """Episodes, frames, fps and cameras from ``meta/info.json``; start poses and tasks from the episode list."""
    try:
        info = json.loads((Path(path) / INFO).read_text())
    except (OSError, ValueError) as exc:
        return DatasetFacts(path, None, None, None, (), (), (), f"metadata unreadable: {type(exc).__name__}")
    cameras = tuple(key.removeprefix(VIDEO_KEY_PREFIX) for key, feature in info.get("features", {}).items()
                    if feature.get("dtype") == "video")
    poses: dict[str, None] = {}
    tasks: dict[str, None] = {}
    episodes_file = Path(path) / EPISODES
    if episodes_file.is_file():
        for line in episodes_file.read_text().splitlines():
            if line.strip():
                row = json.loads(line)
                poses.setdefault(str(row.get("pose", "?")), None)
                for task in row.get("tasks", []):
                    tasks.setdefault(task, None)
    return DatasetFacts(path, info.get("total_episodes"), info.get("total_frames"), info.get("fps"), cameras,
                        tuple(poses), tuple(tasks))
