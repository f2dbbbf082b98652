"""``handprior sensitivity``: which start-pose joints drive a policy's hand choice, from open-loop queries only."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional

import typer

from handprior import IMAGE_SIZE, MAX_IMAGE_SIDE, fileio
from handprior.cli import app
from handprior.cli._common import InputError, err, input_errors, progress
from handprior.cli._outputs import Input, Output, check_outputs, derived
from handprior.sensitivity.openloop import DEFAULT_DELTA_DEG, SensitivitySettings


def _split(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


@app.command("sensitivity")
def sensitivity_command(
    policy: str = typer.Option(..., "--policy", help="[NAME=]SPEC: builtin:CKPT_DIR | groot:tcp://HOST:PORT | "
                               "python:MODULE:FACTORY | scripted."),
    pose: str = typer.Option(..., "--pose", help="The base pose (a name in --poses)."),
    poses: Optional[Path] = typer.Option(None, "--poses", help="Pose file (default: the shipped 17-pose set)."),
    joints: str = typer.Option("arms", "--joints", help="arms (14), all (28), or names: R3,R5 / right_elbow_joint."),
    delta: str = typer.Option(f"{DEFAULT_DELTA_DEG:g}", "--delta", help="δ in degrees; several (1,3,6) sweep δ, the first ranks."),
    seeds: int = typer.Option(len(SensitivitySettings.seeds), "--seeds", min=1,
                              help="Seeds (apple jitter, policy seed) per apple location."),
    seed: int = typer.Option(0, "--seed", min=0, help="First seed; seeds are SEED..SEED+N-1."),
    locations: str = typer.Option(",".join(SensitivitySettings.locations), "--locations",
                                   help="Apple locations of every probe pose."),
    queries: int = typer.Option(SensitivitySettings.queries, "--queries", min=1,
                                help="Queries per sample: 1 open loop; k runs k-1 chunks "
                                "closed loop first (a short closed-loop prefix)."),
    steps_per_query: int = typer.Option(SensitivitySettings.steps_per_query, "--steps-per-query", min=1,
                                         help="Rows executed per prefix query."),
    cameras: Optional[str] = typer.Option(None, "--cameras", help="Cameras to render (default: the policy's own, "
                                          "else all three)."),
    image_size: Optional[int] = typer.Option(None, "--image-size", min=16, max=MAX_IMAGE_SIDE, help="Image side, pixels (default: the "
                                             "policy's own, else 128)."),
    source: Optional[str] = typer.Option(None, "--source", help="Source pose for the suggested `poses swap` and for "
                                         "--validation-swaps."),
    validation_swaps: Optional[Path] = typer.Option(
        None, "--validation-swaps", help="Also write the single-joint swaps (base ← --source) of the top-3 and "
        "bottom-3 joints as a pose file for `handprior eval --interventions`; the result file records them."),
    n_boot: int = typer.Option(SensitivitySettings.n_boot, "--n-boot", min=100, help="Bootstrap replicates."),
    out: Path = typer.Option(Path("sensitivity.json"), "--out", help="Result file (handprior.sensitivity/1); the "
                             "bar chart goes beside it (.png)."),
    as_json: bool = typer.Option(False, "--json", help="Print only {pose, policy, joints ranked by |dH|} on stdout."),
) -> None:
    """Differentiate the early HandPriorScore with respect to each start-pose joint (open loop, queries only).

    Every joint is moved by ±δ (feasibility-checked); the first observation is rendered with the apple at each
    location for several seeds and the policy is queried without stepping physics. Costs a GR00T user only
    queries: (1 + 2 × joints) × locations × seeds of them.
    """
    from handprior.threads import make_single_threaded

    make_single_threaded()
    from handprior.policies.registry import parse_policy_spec
    from handprior.sensitivity.openloop import parse_joint_set, swap_suggestion
    from handprior.sensitivity.chart import save_sensitivity_chart
    from handprior.evaluation.engine import check_conditions

    with input_errors():
        check_outputs([Output("--out", out), derived("--out", out, ".png"),
                       *([Output("--validation-swaps", validation_swaps)] if validation_swaps else [])],
                      [Input("--poses", poses) if poses else None])
        spec = parse_policy_spec(policy)
        if cameras is not None:
            check_conditions(("left",), ("none",), tuple(_split(cameras)))
        pose_set = _pose_set(poses)
        base = _pose(pose_set, pose, poses).values
        if validation_swaps is not None and source is None:
            raise InputError("--validation-swaps needs --source POSE (the pose the swapped joints come from)")
        source_pose = None if source is None else _pose(pose_set, source, poses)
        try:
            deltas = tuple(math.radians(float(d)) for d in _split(delta))
        except ValueError:
            raise InputError(f"--delta: expected degrees such as 3 or 1,3,6, got {delta!r}") from None
        settings = SensitivitySettings(joints=parse_joint_set(joints), deltas=deltas, locations=tuple(_split(locations)),
                                       seeds=tuple(range(seed, seed + seeds)), queries=queries,
                                       steps_per_query=steps_per_query, n_boot=n_boot)
        result, checks = _measure(spec, pose, base, settings, cameras, image_size)
        doc = result.as_json()
        if validation_swaps is not None:
            doc["validation"] = _validation(result, _pose(pose_set, pose, poses), source_pose, checks, validation_swaps)
        checks.env.close()
    fileio.write_json(out, doc, indent=1)
    png = save_sensitivity_chart(result, out.with_suffix(".png"))
    _print_table(result)
    err.print(f"{result.n_queries} queries in {result.seconds:.1f} s", highlight=False)
    err.print("test the top joints closed loop: " + swap_suggestion(result, str(poses or "poses.json"), source),
              highlight=False, soft_wrap=True)
    err.print(f"wrote {out} and {png}", highlight=False, soft_wrap=True)
    if as_json:
        print(json.dumps(result.summary_json()))


def _measure(spec, pose: str, base, settings, cameras: str | None, image_size: int | None):
    """Build the policy and an env rendering what it needs, and measure (with a progress bar); also returns the
    feasibility checks in that env."""
    from handprior.poses.check import SimulatorChecks
    from handprior.policies.registry import make_policy
    from handprior.sensitivity.openloop import measure_sensitivity
    from handprior.sim.env import PickAppleEnv
    from handprior.vocabulary import CAMERAS

    built = make_policy(spec, chunk=settings.steps_per_query)
    cams = tuple(_split(cameras)) if cameras is not None else tuple(getattr(built, "cameras", CAMERAS))
    size = (image_size, image_size) if image_size else tuple(getattr(built, "image_size", IMAGE_SIZE))
    env = PickAppleEnv(cameras=cams, image_size=size, render_every=settings.steps_per_query,
                       apple_jitter=settings.apple_jitter)
    checks = SimulatorChecks(env=env)
    with progress() as bar:
        task = bar.add_task("queries", total=None, status=f"{spec.name} at {pose}")
        result = measure_sensitivity(env, built, pose, base, spec.name, settings, checks.problems,
                                     on_query=lambda done, total: bar.update(task, completed=done, total=total))
    return result, checks


def _validation(result, base, source, checks, path: Path) -> dict:
    """Write the validation swaps to ``path``; the result file's ``validation`` entry."""
    from handprior.poses.posefile import save_pose_set
    from handprior.sensitivity.validation import validation_swaps

    swaps, rows = validation_swaps(result, base, source, checks.problems)
    save_pose_set(swaps, path)
    for row in rows:
        if "refused" in row:
            err.print(f"validation swap {row['condition']} refused: {row['refused']}", highlight=False)
    err.print(f"wrote {path}: evaluate it with handprior eval --interventions {path}", highlight=False, soft_wrap=True)
    return {"source": source.name, "swaps_file": str(path), "joints": rows}


def _pose_set(poses: Path | None):
    from handprior.embodiment import load_embodiment
    from handprior.poses.defaults import shipped_default_set
    from handprior.poses.posefile import load_pose_set

    return shipped_default_set() if poses is None else load_pose_set(poses, load_embodiment())


def _pose(pose_set, name: str, poses: Path | None):
    if name not in pose_set:
        raise InputError(f"{poses or 'the shipped pose set'}: unknown pose {name!r}: it has {', '.join(pose_set)}")
    return pose_set[name]


def _print_table(result) -> None:
    from rich.table import Table

    from handprior.embodiment import short_name

    table = Table(title=f"{result.policy} at {result.pose}: ∂X/∂q_j per radian (95 % bootstrap interval)",
                  title_justify="left")
    for column in ("rank", "joint", "method", "dH", "dH_prior", "dH_target"):
        table.add_column(column)
    for rank, js in enumerate(result.ranked(), 1):
        cells = []
        for q in ("h", "h_prior", "h_target"):
            d = js.derivative.get(q)
            lo, hi = js.ci95.get(q, (math.nan, math.nan))
            cells.append("—" if d is None or not math.isfinite(d) else f"{d:+.3f} [{lo:+.3f}, {hi:+.3f}]")
        table.add_row(str(rank), f"{short_name(js.joint)} {js.name}", js.method + (" *" if js.reason else ""), *cells)
    if any(js.reason for js in result.ranked()):
        table.caption = "* a side was refused as infeasible (see the result file)"
    err.print(table)
