"""``handprior eval``: closed-loop rollouts of policies × poses × apple locations × conditions."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from handprior import MAX_IMAGE_SIDE
from handprior.cli import app
from handprior.cli._common import InputError, err, fail, input_errors, labelled, progress
from handprior.cli._outputs import Input, Output, check_outputs
from handprior.evaluation.rollout import RolloutSettings
from handprior.vocabulary import OK


def _split(text: str, flag: str) -> list[str]:
    """The comma-separated items of ``flag``'s value; an empty list (``--select ,``) is refused."""
    parts = [part.strip() for part in text.split(",") if part.strip()]
    if not parts:
        raise InputError(f"{flag}: {text!r} names nothing; give one or more comma-separated names")
    return parts


def _image_size(text: str) -> tuple[int, int]:
    """``--image-size``: ``S`` (S × S) or ``HxW`` (height × width, e.g. a GR00T model fine-tuned on 480x640 frames),
    each side at least 16 pixels."""
    height, sep, width = text.lower().partition("x")
    try:
        size = (int(height), int(width if sep else height))
    except ValueError:
        raise InputError(f"--image-size: {text!r} is not S or HxW (e.g. 128 or 480x640)") from None
    if min(size) < 16 or max(size) > MAX_IMAGE_SIDE:
        raise InputError(f"--image-size: {text!r}: each side must be 16 to {MAX_IMAGE_SIDE} pixels")
    return size


def _size_text(size: tuple[int, int]) -> str:
    """An image size as ``--image-size`` spells it: ``S`` when square, else ``HxW``."""
    height, width = size
    return str(height) if height == width else f"{height}x{width}"


_EpisodeStart = Annotated[
    int, typer.Option("--episode-start", min=0, help="Index of the first episode: runs indices K..K+N-1 of every cell for "
        "--episodes N. Seeds depend only on (--seed, location, index), so a later K gives fresh episodes that still "
        "pair across policies, poses and conditions (e.g. to confirm a pose chosen on episodes 0..N-1)."),
]

_Interventions = Annotated[
    Optional[Path], typer.Option("--interventions", help="Pose file of counterfactual poses (e.g. from `handprior poses swap`); each runs as a "
        "condition of the base pose named in its provenance."),
]

_QueryTimeout = Annotated[
    float, typer.Option("--query-timeout",
        help="Seconds one policy query may take before the episode fails with `timeout` (enforced from outside "
        "the policy's process too)."),
]

_RetryFailed = Annotated[
    bool, typer.Option("--retry-failed", help="On resume, re-run every committed episode that is not ok (by default only "
        "timeout and connection_lost episodes are re-run)."),
]

_Representations = Annotated[
    bool, typer.Option("--representations/--no-representations",
        help="On baseline episodes, also run each query with zero-filled wrist images and store the policy's representations."),
]

_EnvsPerWorker = Annotated[
    int, typer.Option("--envs-per-worker", help="Episodes each worker steps side by side, with one batched policy "
        "query per control round (a GR00T server gets one request for all of them). Episodes are identical for "
        "every value; local backend only."),
]

_EarlyEnd = Annotated[
    bool, typer.Option("--early-end/--no-early-end",
        help="End an episode once its apple rests beyond both arms' reach after the decision window (its labels can "
        "no longer change: docs/rollout_store.md); --no-early-end runs every episode to its last step."),
]

_RecordVideo = Annotated[
    int, typer.Option("--record-video", min=0, help="Keep H.264 videos of K episodes per cell, plus the first of every failure "
        "stage and every wrong-hand episode (RUN_DIR/videos/; docs/rollout_store.md)."),
]


@app.command("eval")
def eval_command(
    policy: List[str] = typer.Option(
        ..., "--policy", help="[NAME=]SPEC, repeatable. SPEC: scripted[?hand=left] | builtin:CKPT_DIR | "
        "groot:tcp://HOST:PORT[?layout=auto|n1.5|n1.5-obs|n1.6|n1.6-sim&jpeg=90&cameras=cam_high=rs_view&timeout=15]."
    ),
    poses: Path = typer.Option(..., "--poses", help="Pose-set file (handprior.poses/1), e.g. from `handprior poses build`."),
    select: Optional[str] = typer.Option(None, "--select", help="Comma-separated pose names to evaluate (default: all)."),
    locations: str = typer.Option("left,center,right", "--locations", help="Apple locations."),
    episodes: int = typer.Option(20, "--episodes", min=1, help="Episodes per (policy, pose, location, condition)."),
    episode_start: _EpisodeStart = 0,
    mask: str = typer.Option("none", "--mask", help="Conditions: none and/or wrist masks left,right,both (comma-separated)."),
    interventions: _Interventions = None,
    workers: int = typer.Option(0, "--workers", min=0, help="Worker processes (default 0: one per CPU core)."),
    envs_per_worker: _EnvsPerWorker = 1,
    backend: str = typer.Option("local", "--backend", help="local (process pool) or ray."),
    ray_address: Optional[str] = typer.Option(
        None, "--ray-address", "--address", help="Ray cluster address (default: start Ray locally; docs/running.md)."
    ),
    seed: int = typer.Option(0, "--seed", min=0, help="Base seed of episode seeds and execution order."),
    steps_per_query: int = typer.Option(RolloutSettings.steps_per_query, "--steps-per-query", min=1,
                                         help="Control steps executed per policy query."),
    max_steps: int = typer.Option(RolloutSettings.max_steps, "--max-steps", min=1, help="Episode length limit in control steps (20 Hz)."),
    image_size: str = typer.Option(_size_text(RolloutSettings.image_size), "--image-size",
                                   help="Camera images, pixels: S (S×S) or HxW, e.g. 480x640 for a GR00T model "
                                   "fine-tuned on such frames (docs/groot.md)."),
    cameras: str = typer.Option(",".join(RolloutSettings.cameras), "--cameras", help="Cameras rendered for the policy."),
    query_timeout: _QueryTimeout = RolloutSettings.query_timeout_s,
    retry_failed: _RetryFailed = False,
    no_retry: bool = typer.Option(False, "--no-retry", help="On resume, keep every committed episode, faults included."),
    representations: _Representations = RolloutSettings.representations,
    early_end: _EarlyEnd = RolloutSettings.end_impossible,
    record_video: _RecordVideo = 0,
    out: Path = typer.Option(..., "--out", help="RUN_DIR; re-running the same command resumes it (checking the "
                             "committed files and re-running damaged and transiently failed episodes)."),
) -> None:
    """Evaluate policies closed loop; every finished episode is committed to RUN_DIR at once.

    Episode k of every cell shares its seed and apple placement, so conditions pair with their baseline
    episode by episode. A policy that returns NaN, a wrong shape, raises or hangs fails that episode with a
    recorded status, and a worker process that dies is replaced (its episode: worker_crashed); the run goes
    on and exits 0.
    """
    from handprior.evaluation.backends import WorkerPool, default_workers
    from handprior.evaluation.engine import check_run_options, worker_context
    from handprior.evaluation.rollout import RolloutSettings
    from handprior.policies.registry import parse_policy_specs
    from handprior.rollout_video import RolloutVideo

    with input_errors():
        check_outputs([Output("--out", out, "run_dir")],
                      [Input("--poses", poses), Input("--interventions", interventions) if interventions else None])
        specs = parse_policy_specs(policy)
        check_run_options(out, backend, workers, retry_failed, no_retry, envs_per_worker)
        settings = RolloutSettings(
            steps_per_query=steps_per_query,
            max_steps=max_steps,
            cameras=tuple(_split(cameras, "--cameras")),
            image_size=_image_size(image_size),
            query_timeout_s=query_timeout,
            representations=representations,
            end_impossible=early_end,
        )
        conditions = (tuple(_split(locations, "--locations")), tuple(_split(mask, "--mask")))
        plan = _plan(specs, poses, select, interventions, conditions, episodes, episode_start, seed, settings)
    n_workers = workers or default_workers()
    recording = RolloutVideo(record_video) if record_video else None
    # Workers start only once every input is checked: a bad pose file or name costs no process.
    context = worker_context(settings, specs, recording, envs_per_worker)
    pool = WorkerPool(context, n_workers) if backend == "local" else None
    try:
        _run(plan, out, backend, n_workers, ray_address, retry_failed, no_retry, pool, recording)
    except BaseException:
        if pool is not None:
            pool.terminate()
        raise
    if pool is not None:
        pool.close()


def _plan(specs, poses: Path, select: str | None, interventions: Path | None, conditions: tuple, episodes: int,
          episode_start: int, seed: int, settings):
    """The evaluation plan of the parsed flags: the pose files read, the plan checking the rest."""
    from handprior.embodiment import load_embodiment
    from handprior.evaluation.engine import EvaluationPlan
    from handprior.interventions.pose_conditions import pose_interventions
    from handprior.poses.posefile import load_pose_set, poses_from_names

    embodiment = load_embodiment()
    pose_set = load_pose_set(poses, embodiment)
    names = _split(select, "--select") if select is not None else list(pose_set)
    counterfactuals = ()
    if interventions is not None:
        file_poses = load_pose_set(interventions, embodiment)
        counterfactuals = tuple(pose_interventions(file_poses.values(), pose_set, interventions))
    locations, masks = conditions
    return EvaluationPlan(
        policies=tuple(specs), poses=poses_from_names(names, pose_set), locations=locations, episodes=episodes,
        episode_start=episode_start, masks=masks, interventions=counterfactuals, seed=seed, settings=settings,
        pose_set_hash=pose_set.content_hash(),
    )


def _run(plan, out: Path, backend: str, n_workers: int, ray_address, retry_failed: bool, no_retry: bool,
         pool, recording) -> None:
    """Run ``plan`` with a progress bar and print the summary."""
    from rich.table import Table

    from handprior.evaluation.engine import ManifestMismatch, run_evaluation
    from handprior.evaluation.store import StoreError, StoreLockedError

    bar = progress()
    task_ids: dict[str, int] = {}

    def on_start(summary, pending: int) -> None:
        _report_repairs(summary, out)
        if summary.skipped or summary.retried:
            retried = sum(summary.retried.values())
            why = f" ({retried} re-run: " + ", ".join(f"{k} {v}" for k, v in sorted(summary.retried.items())) + ")"
            err.print(f"resuming {out}: {summary.skipped} episodes already committed, {pending} to run"
                      + (why if retried else ""), highlight=False, soft_wrap=True)
        task_ids["eval"] = bar.add_task("eval", total=pending, status="")
        bar.start()

    def on_result(task, result, summary) -> None:
        tallies = " ".join(f"{name} {ok}/{n}" for name, (ok, n) in sorted(summary.success.items()))
        faults = sum(v for k, v in summary.status.items() if k != OK)
        bar.update(task_ids["eval"], advance=1, status=f"success {tallies}" + (f" faults {faults}" if faults else ""))

    retry = "failed" if retry_failed else "none" if no_retry else "transient"
    try:
        summary = run_evaluation(plan, out, backend, n_workers, ray_address, on_start, on_result, retry=retry,
                                 pool=pool, recording=recording)
    except (ManifestMismatch, StoreLockedError, StoreError) as exc:
        bar.stop()
        fail(str(exc))
    bar.stop()

    retried = sum(summary.retried.values())
    table = Table(title=f"{out}: {summary.ran} episodes run ({retried} of them re-runs), {summary.skipped} already there")
    table.add_column("policy")
    table.add_column("success (ok episodes)", justify="right")
    for name, (ok, n) in sorted(summary.success.items()):
        table.add_row(name, f"{ok}/{n}")
    err.print(table)
    faults = {k: v for k, v in summary.status.items() if k != OK}
    if faults:
        err.print("episodes that failed with a fault: " + ", ".join(f"{k} {v}" for k, v in sorted(faults.items())))
    err.print(f"wrote {out}  (read it with: handprior metrics {out})")


def _report_repairs(summary, out: Path) -> None:
    """Say which committed files did not read back and where they were moved."""
    if summary.damaged:
        err.print(labelled("repaired:", "yellow", f"{len(summary.damaged)} committed episode(s) of {out} did not "
                           "read back and will run again:"), soft_wrap=True)
        for problem in list(summary.damaged.values())[:10]:
            err.print(f"  {problem}", highlight=False, soft_wrap=True)
    if summary.orphaned:
        err.print(labelled("repaired:", "yellow", f"{summary.orphaned} step/reps file(s) without an episode row"),
                  soft_wrap=True)
    if summary.moved_to is not None:
        err.print(f"  moved aside to {summary.moved_to}", highlight=False, soft_wrap=True)
