"""``handprior sweep``: a grid of start poses evaluated closed loop, drawn as success and H_prior heat maps."""

from __future__ import annotations

import math
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer

from handprior import fileio
from handprior import MAX_IMAGE_SIDE
from handprior.cli import app
from handprior.cli._common import InputError, err, fail, input_errors, progress
from handprior.cli._outputs import Input, Output, check_outputs
from handprior.cli.metrics import WINDOW_HELP, check_window
from handprior.evaluation.rollout import RolloutSettings
from handprior.metrics.cells import MetricParams

SWEEP_FILES = ("poses.json", "sweep.json", "success.png", "h_prior.png")
"""The files a sweep writes in SWEEP_DIR beside its rollout store run/."""


def _split(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


@app.command("sweep")
def sweep_command(
    policy: str = typer.Option(..., "--policy", help="[NAME=]SPEC of the one policy to map."),
    plane: str = typer.Option("pc1,pc2", "--plane", help="Two principal components of the training first frames "
                              "(arm joints), e.g. pc1,pc2."),
    joints: Optional[str] = typer.Option(None, "--joints", help="Instead of --plane: two joints, e.g. R3,R5, "
                                         "around --base."),
    base: Optional[str] = typer.Option(None, "--base", help="With --joints: the pose (in --poses) the grid is around."),
    grid: str = typer.Option("7x7", "--grid", help="Points along the first × second axis."),
    span: Optional[float] = typer.Option(None, "--span", help="Half-width: standard deviations of the training "
                                         "states (plane, default 2.5) or radians (joints, default 0.5)."),
    dataset: Optional[List[Path]] = typer.Option(None, "--dataset", help="Training dataset(s) whose first frames "
                                                 "define the plane and are drawn (repeatable)."),
    poses: Optional[Path] = typer.Option(None, "--poses", help="Pose file whose poses are drawn (training ◆, "
                                         "evaluation ●); default the shipped 17-pose set."),
    episodes: int = typer.Option(2, "--episodes", min=1, help="Episodes per point and apple location."),
    locations: str = typer.Option("left,right", "--locations", help="Apple locations."),
    workers: int = typer.Option(0, "--workers", min=0, help="Worker processes (default: one per CPU core)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Base seed of the episode seeds."),
    image_size: int = typer.Option(RolloutSettings.image_size[0], "--image-size", min=16, max=MAX_IMAGE_SIDE,
                                    help="Camera image side, pixels."),
    cameras: str = typer.Option(",".join(RolloutSettings.cameras), "--cameras", help="Cameras rendered."),
    max_steps: int = typer.Option(RolloutSettings.max_steps, "--max-steps", min=1, help="Episode length limit in control steps (20 Hz)."),
    window: str = typer.Option(MetricParams.DEFAULT_WINDOW, "--window", help=WINDOW_HELP, callback=check_window),
    out: Path = typer.Option(..., "--out", help="SWEEP_DIR: poses.json, run/ (a rollout store), sweep.json, "
                             "success.png, h_prior.png; re-running resumes it."),
) -> None:
    """Map success and H_prior over a grid of start poses; infeasible points are refused with the reason."""
    from handprior.embodiment import load_embodiment
    from handprior.evaluation.engine import EvaluationPlan, check_resumes
    from handprior.policies.registry import parse_policy_spec
    from handprior.poses import sweep
    from handprior.poses.check import SimulatorChecks
    from handprior.poses.defaults import shipped_default_set
    from handprior.poses.posefile import load_pose_set, save_pose_set

    with input_errors():
        _check_flags(out, poses, dataset, span, locations, cameras)
        spec = parse_policy_spec(policy)
        shape = sweep.parse_grid(grid)
        pose_set = shipped_default_set() if poses is None else load_pose_set(poses, load_embodiment())
        states = _training_states(dataset)
        fit, axes, coordinates = _grid(plane, joints, base, pose_set, states, shape, span)
        checks = SimulatorChecks()
        with progress(transient=True) as bar:
            task = bar.add_task("feasibility", total=shape[0] * shape[1], status="")
            checked = sweep.checked_grid("joints" if joints else "plane", axes, coordinates, checks.problems,
                                         lambda done, total: bar.update(task, completed=done))
        refused = checked.refused()
        for name, problems in checked.refused_problems().items():
            # a point in the table lists every link that touches it; sweep.json keeps them all
            shown = "; ".join(problems[:3]) + (f"; and {len(problems) - 3} more" if len(problems) > 3 else "")
            err.print(f"refused {name}: {shown}", highlight=False, soft_wrap=True)
        points = checked.pose_set()
        if not len(points):
            raise InputError(f"every one of the {shape[0] * shape[1]} grid points is infeasible; choose a smaller --span")
        locs = tuple(_split(locations))
        plan = EvaluationPlan(
            policies=(spec,), poses={n: tuple(map(float, p.values)) for n, p in points.items()}, locations=locs,
            episodes=episodes, seed=seed, pose_set_hash=points.content_hash(),
            settings=RolloutSettings(max_steps=max_steps, cameras=tuple(_split(cameras)),
                                     image_size=(image_size, image_size), representations=False),
        )
        check_resumes(plan, out / "run")  # before poses.json is written: a refused sweep changes nothing
        save_pose_set(points, out / "poses.json")
    _evaluate(plan, out / "run", workers, f"{len(points)} points, {len(refused)} refused")
    results, window_steps = _point_results(out / "run", window)
    meta = {"policy": spec.name, "spec": str(spec), "episodes": episodes, "locations": list(locs), "window": window_steps,
            "span": span, "run": str(out / "run"), "pca": None if fit is None else {
                "space": fit.space, "n_samples": fit.n_samples,
                "explained_variance_ratio": fit.explained_variance_ratio[:2].tolist()}}
    doc = sweep.sweep_document(checked, results, meta)
    fileio.write_json(out / "sweep.json", doc, indent=1)
    pngs = sweep.save_heatmaps(doc, out, _overlay(pose_set, states, fit, axes, joints))
    ok = [p for p in doc["points"] if "refused" not in p]
    mean = np.nanmean([p.get("success_rate", np.nan) for p in ok]) if ok else float("nan")
    err.print(f"{len(ok)} points evaluated ({episodes} × {len(locs)} episodes each), {len(refused)} refused; "
              f"mean success {mean:.2f}", highlight=False)
    print(f"wrote {out / 'sweep.json'}, {', '.join(str(p) for p in pngs)} and the run {out / 'run'}")


def _check_flags(out: Path, poses: Path | None, datasets: list[Path] | None, span: float | None, locations: str,
                 cameras: str) -> None:
    """Refuse, before any work, outputs that would touch an input, a non-positive span, unknown words."""
    from handprior.evaluation.engine import check_conditions

    check_outputs([Output("--out", out, "directory"), Output("--out", out / "run", "run_dir"),
                   *(Output(f"the {name} of --out {out},", out / name) for name in SWEEP_FILES)],
                  [Input("--poses", poses) if poses else None, *(Input("--dataset", d) for d in datasets or [])])
    if span is not None and not (math.isfinite(span) and span > 0):
        raise InputError(f"--span {span:g}: the grid's half-width must be a positive number")
    check_conditions(tuple(_split(locations)), ("none",), tuple(_split(cameras)))


def _evaluate(plan, run: Path, workers: int, status: str) -> None:
    """Run the plan into ``run`` through the evaluation runner, with a progress bar."""
    from handprior.evaluation.backends import default_workers
    from handprior.evaluation.engine import ManifestMismatch, run_evaluation
    from handprior.evaluation.store import StoreLockedError

    bar = progress()
    ids: dict[str, int] = {}

    def on_start(summary, pending: int) -> None:
        ids["eval"] = bar.add_task("sweep", total=pending, status=status)
        bar.start()

    try:
        run_evaluation(plan, run, "local", workers or default_workers(), None, on_start,
                       lambda task, result, summary: bar.update(ids["eval"], advance=1))
    except (ManifestMismatch, StoreLockedError) as exc:
        bar.stop()
        fail(str(exc))
    bar.stop()


def _training_states(datasets: list[Path] | None) -> np.ndarray | None:
    if not datasets:
        return None
    from handprior.poses.initial_states import read_initial_states

    return read_initial_states(datasets).states


def _grid(plane: str, joints: str | None, base: str | None, pose_set, states, shape, span):
    """(PCA fit or None, axis labels, (x, y, values)) of the requested grid."""
    from handprior.embodiment import joint_index
    from handprior.poses import sweep
    from handprior.poses.pca import fit_pca

    if joints:
        names = _split(joints)
        if len(names) != 2 or base is None:
            raise InputError("--joints needs exactly two joints (e.g. R3,R5) and --base POSE")
        if joint_index(names[0]) == joint_index(names[1]):
            raise InputError(f"--joints {joints}: two different joints, one per axis")
        if base not in pose_set:
            raise InputError(f"--base: unknown pose {base!r}: the pose set has {', '.join(pose_set)}")
        indices = (joint_index(names[0]), joint_index(names[1]))
        grid = sweep.joint_grid(pose_set[base].values, indices, shape, sweep.DEFAULT_SPAN_RAD if span is None else span)
        return None, sweep.joint_axes(indices), grid
    components = _split(plane.lower())
    if len(components) != 2 or not all(c.startswith("pc") and c[2:].isdigit() for c in components):
        raise InputError(f"--plane: expected two components such as pc1,pc2, got {plane!r}")
    if components[0] == components[1]:
        raise InputError(f"--plane {plane}: two different components, one per axis")
    if states is None:
        raise InputError("--plane needs the training first frames: give --dataset DIR (repeatable)")
    fit = fit_pca(states, arms_only=True)
    chosen = (int(components[0][2:]), int(components[1][2:]))
    for c in chosen:
        fit.direction(c)  # raises naming a component the fit does not have
    grid = sweep.plane_grid(fit, states.mean(axis=0), shape, chosen, sweep.DEFAULT_SPAN_SD if span is None else span)
    return fit, (f"PC{chosen[0]}", f"PC{chosen[1]}"), grid


def _point_results(run: Path, window: str) -> tuple[dict[str, dict], int]:
    """Per sweep point: success k/n and rate, H_prior over ``window`` (σ pooled over the sweep's own episodes, as
    ``handprior report RUN`` pools it); and the window in steps."""
    from handprior.sources import load_sources

    result = load_sources([run]).metrics(window)
    out = {}
    for cell in result.cells:
        s = cell.stats
        h = s.h_prior
        out[cell.pose] = {"k": int(s.success.k), "n": int(s.success.n),
                          "success_rate": float(s.success.value) if s.success.n else None,
                          "h_prior": float(h) if np.isfinite(h) else None}
    return out, result.params.window


def _overlay(pose_set, states, fit, axes, joints) -> dict[str, list[tuple[str, float, float]]]:
    """Training first frames, training poses and evaluation poses in the grid's coordinates."""
    from handprior.embodiment import joint_index
    from handprior.poses.pca_map import pose_kind

    if fit is not None:
        components = [int(a[2:]) - 1 for a in axes]

        def where(q):
            return fit.project(q)[components]
    else:
        indices = [joint_index(n) for n in _split(joints)]

        def where(q):
            return np.asarray(q)[indices]

    overlay: dict[str, list] = {"training_states": [], "training": [], "evaluation": []}
    if states is not None:
        overlay["training_states"] = [("", *map(float, where(q))) for q in states]
    for name, pose in pose_set.items():
        kind = pose_kind(pose.provenance, name, None)
        overlay["training" if kind == "training" else "evaluation"].append((name, *map(float, where(pose.values))))
    return overlay
