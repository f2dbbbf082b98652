"""``handprior poses``: build, check, map (PCA), swap, augment and mirror initial-pose sets.

Pose files follow DESIGN.md's ``handprior.poses/1`` schema. Joint names are the model's (``right_elbow_joint``) or
the paper's zero-based short form (``R3``). Every command that writes prints where; bad input exits 1 with a
message naming the file, pose and field or joint.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table
from rich.text import Text

from handprior import fileio
from handprior import MAX_IMAGE_SIDE
from handprior.cli import app
from handprior.cli._common import InputError, err, fail, input_errors, progress
from handprior.cli._outputs import Input, Output, check_outputs, derived
from handprior.cli.metrics import WINDOW_HELP, check_window
from handprior.embodiment import JOINT_NAMES, group_indices, joint_index, short_name
from handprior.metrics.cells import MetricParams
from handprior.poses.posefile import Pose, PoseSet, load_pose_set, save_pose_set
from handprior.vocabulary import NO_CONDITION

poses_app = typer.Typer(
    help="Initial-pose sets: the default 17 poses, feasibility, PCA map, joint swaps, augmentation, mirror.",
    no_args_is_help=True,
)
app.add_typer(poses_app, name="poses")

out = Console(markup=False)
"""Results (tables, "wrote …") go to stdout; progress and errors to stderr."""


@functools.lru_cache(maxsize=1)
def _simulator():
    from handprior.poses.check import SimulatorChecks

    return SimulatorChecks()


def _load(path: Path, limits: bool = True) -> PoseSet:
    """Read a pose file; with ``limits`` also refuse values past the joint limits (naming pose and joint)."""
    embodiment = None
    if limits:
        from handprior.embodiment import load_embodiment

        embodiment = load_embodiment()
    return load_pose_set(path, embodiment)


def _pose(poses: PoseSet, name: str, path: Path) -> Pose:
    if name not in poses:
        raise InputError(f"{path}: unknown pose {name!r}: the file has {', '.join(poses)}")
    return poses[name]


def _say(message: str) -> None:
    """A result line on stdout, never wrapped (paths stay whole for copying and for scripts)."""
    out.print(message, highlight=False, soft_wrap=True)


def _write(poses: PoseSet, path: Path) -> None:
    save_pose_set(poses, path)
    _say(f"wrote {len(poses)} poses to {path}")


def _write_default_set(poses: PoseSet, path: Path) -> None:
    """Write the 17-pose set and show |teleop_default − right_sim| per right-arm joint."""
    from handprior.poses.defaults import teleop_contrast

    _write(poses, path)
    contrast = ", ".join(f"{joint} {value:.3f}" for joint, value in teleop_contrast(poses).items())
    _say(f"|teleop_default − right_sim| per right-arm joint (rad): {contrast}")


def _design_collector(bar, task, workers: int):
    """Collects a built-in design's parts at their derivation size (no cameras), advancing ``bar``'s ``task``."""
    try:
        from handprior.designs.collect import collect_configs
        from handprior.evaluation.collect import collect_dataset
    except ImportError as exc:
        raise InputError(f"--regenerate needs handprior collect, which is not available here ({exc})") from None

    def collect(design, root):
        for config in collect_configs(design, root, size="derivation", cameras="none", workers=workers):
            bar.update(task, status=Path(config.out).name)
            collect_dataset(config, on_episode=lambda episode, summary: bar.advance(task))

    return collect


def _parse_joints(spec: str) -> list[int] | None:
    if spec.strip().lower() == "auto":
        return None
    names = [n.strip() for n in spec.split(",") if n.strip()]
    if not names:
        raise InputError("--joints: name at least one joint, or 'auto'")
    try:
        return [joint_index(n) for n in names]
    except KeyError as exc:
        raise InputError(f"--joints: {exc.args[0]}") from None


def _parse_roles(specs: list[str]) -> dict[str, list[Path]]:
    from handprior.poses.defaults import ROLES

    roles: dict[str, list[Path]] = {}
    for spec in specs:
        role, sep, directory = spec.partition("=")
        if not sep or role not in ROLES or not directory:
            raise typer.BadParameter(
                f"{spec!r}: expected ROLE=DIR with ROLE one of {', '.join(ROLES)}", param_hint="--from-dataset"
            )
        roles.setdefault(role, []).append(Path(directory))
    return roles


# -- build ------------------------------------------------------------------------------------------------------


@poses_app.command()
def build(
    out_path: Path = typer.Option(Path("poses.json"), "--out", help="Pose file to write."),
    regenerate: bool = typer.Option(
        False, help="Derive the set again: collect the built-in designs at derivation size (fixed seeds, no cameras)."
    ),
    from_dataset: Optional[List[str]] = typer.Option(
        None, metavar="ROLE=DIR", help="Derive from your datasets (repeatable; roles above)."
    ),
    workers: int = typer.Option(1, min=1, help="Collect worker processes for --regenerate."),
    collect_dir: Optional[Path] = typer.Option(
        None, help="Keep the datasets --regenerate collects here (default: a temporary directory)."
    ),
    inputs_out: Optional[Path] = typer.Option(
        None, help="Also write the first frames the set was derived from (handprior.initial_states/1)."
    ),
) -> None:
    """Write the default 17-pose set: the shipped package data, or derived again.

    pose01–08, pose_mean, zero, left_sim, right_sim, teleop_default,
    dataset_mean, left_real, right_real, synthetic_unseen (docs/poses.md).

    --regenerate collects the built-in designs at their derivation sizes
    (fixed seeds, no cameras) and derives the set from their first frames.

    --from-dataset ROLE=DIR derives it from your datasets (a role may take
    several DIRs, read in order; roles not given keep the built-in frames):

    coupled: the target-coupled two-pose dataset → left_sim and right_sim
    (mean first frame of the left / right-target episodes), teleop_default
    (first right-target episode), dataset_mean (mean of all first frames).

    real: the real-robot dataset → left_real / right_real (first left /
    right-target episode).

    training: the training dataset; synthetic_unseen extrapolates pose_mean
    along PC1 of its first frames' arm joints (1.5 × the farthest frame).
    """
    if regenerate and from_dataset:
        raise typer.BadParameter("use --regenerate or --from-dataset, not both", param_hint="--regenerate")
    from handprior.poses import defaults

    with input_errors():
        _check_build_flags(out_path, inputs_out, collect_dir, from_dataset or [], regenerate)
        if not regenerate and not from_dataset:
            _write_default_set(defaults.shipped_default_set(), out_path)
            return
        simulator = _simulator()
        if regenerate:
            total = sum(d.num_episodes("derivation") for d in defaults.BUILTIN_ROLE_DESIGNS.values())
            with progress() as bar:
                task = bar.add_task("collecting", total=total, status="")
                inputs = defaults.collect_builtin_inputs(_design_collector(bar, task, workers), collect_dir)
        else:
            roles = _parse_roles(from_dataset or [])
            inputs = defaults.inputs_from_datasets(roles, defaults.shipped_inputs())
            kept = [r for r in defaults.ROLES if r not in roles]
            if kept:
                err.print(f"roles {', '.join(kept)}: the built-in first frames", highlight=False)
        poses = defaults.derive_default_set(inputs, simulator.problems)
        _write_default_set(poses, out_path)
        if inputs_out is not None:
            from handprior.poses.initial_states import save_initial_states

            save_initial_states(inputs.as_roles(), inputs_out)
            _say(f"wrote the first frames the set was derived from to {inputs_out}")
        if regenerate:
            _say(defaults.compare_with_shipped(poses))


def _check_build_flags(out_path: Path, inputs_out: Path | None, collect_dir: Path | None, roles: list[str],
                      regenerate: bool) -> None:
    if inputs_out is not None and not regenerate and not roles:
        raise InputError("--inputs-out needs --regenerate or --from-dataset")
    outputs = [Output("--out", out_path)]
    if inputs_out is not None:
        outputs.append(Output("--inputs-out", inputs_out))
    if collect_dir is not None:
        outputs.append(Output("--collect-dir", collect_dir, "directory"))
    check_outputs(outputs, [Input("--from-dataset", Path(spec.partition("=")[2])) for spec in roles])


# -- check ------------------------------------------------------------------------------------------------------


@poses_app.command()
def check(
    poses_file: Path = typer.Argument(..., metavar="POSES", help="Pose file."),
    expert: bool = typer.Option(False, help="Also run the scripted expert from every pose × apple location."),
    episodes: int = typer.Option(1, min=1, help="Expert episodes per pose × location (seeds 0..N-1)."),
) -> None:
    """Is every pose a usable start pose (joint limits, self-collision, table/plate/floor/apple clearance)?

    Exit 1 if any pose is infeasible or, with --expert, if the expert fails from any pose × location.
    """
    from handprior.vocabulary import APPLE_LOCATIONS

    with input_errors():
        poses = _load(poses_file, limits=False)  # limits are reported per pose below
        simulator = _simulator()
        table = Table(title=f"{poses_file}: {len(poses)} poses", title_justify="left")
        table.add_column("pose", overflow="fold")
        table.add_column("feasible", min_width=8)
        if expert:
            table.caption = "expert per apple location: successes/episodes and hands used (L, R), or failure stages"
            for location in APPLE_LOCATIONS:
                table.add_column(location, no_wrap=True)
        failed = []
        with err.status("checking") as status:
            for name, pose in poses.items():
                status.update(f"checking {name}")
                report = simulator.report(name, pose.values, range(episodes) if expert else ())
                row = [name, "ok" if not report.problems else Text("; ".join(report.problems), style="red")]
                if expert:
                    for location in APPLE_LOCATIONS:
                        row.append(_expert_cell([r for r in report.runs if r.location == location]))
                table.add_row(*row)
                if not report.ok:
                    expert_failures = [f"expert failed with the apple {r.location} (seed {r.seed}) at {r.stage}"
                                       for r in report.runs if not r.success]
                    failed.append(f"{name} ({'; '.join([*report.problems, *expert_failures])})")
        out.print(table)
    if failed:
        fail(f"{poses_file}: {len(failed)} pose(s) failed the check: {', '.join(failed)}")
    _say(f"all {len(poses)} poses ok" + (f" and the expert completed all {len(poses) * 3 * episodes} episodes"
                                        if expert else ""))


def _expert_cell(runs) -> Text | str:
    """``✓ 3/3 L/R`` (hands used) or ``✗ 2/3 lift`` (stages failed at); ``—`` when nothing ran."""
    if not runs:
        return "—"
    ok = [r for r in runs if r.success]
    counts = f"{len(ok)}/{len(runs)}"
    if len(ok) == len(runs):
        return Text(f"✓ {counts} {'/'.join(sorted({r.hand[0].upper() for r in ok}))}", style="green")
    return Text(f"✗ {counts} {'/'.join(sorted({r.stage for r in runs if not r.success}))}", style="red")


# -- pca --------------------------------------------------------------------------------------------------------


def _fit(poses: PoseSet, poses_file: Path, datasets: list[Path], arms_only: bool):
    """The PCA fit — on the datasets' first frames, or on the pose set — and what it was fitted on (for provenance
    and titles)."""
    from handprior.poses.initial_states import read_initial_states
    from handprior.poses.pca import fit_pca

    if datasets:
        states = read_initial_states(datasets)
        return fit_pca(states.states, arms_only), f"{len(states)} first frames of {', '.join(map(str, datasets))}"
    values = np.array([p.values for p in poses.values()])
    return fit_pca(values, arms_only), f"the {len(poses)} poses of {poses_file} (no --dataset given)"


@poses_app.command()
def pca(
    poses_files: List[Path] = typer.Argument(..., metavar="POSES...", help="Pose file(s) to project."),
    dataset: Optional[List[Path]] = typer.Option(
        None, help="Training dataset (repeatable): the PCA is fitted on its first frames; its mean is drawn."
    ),
    arms_only: bool = typer.Option(False, help="Fit on the 14 arm joints instead of all 28."),
    training_poses: Optional[str] = typer.Option(
        None, help="Poses to draw as training poses (comma-separated; default: pose01–08 by provenance)."
    ),
    out_path: Path = typer.Option(Path("pca.png"), "--out", help="PNG to write; the coordinates go beside it (.json)."),
) -> None:
    """PCA map of evaluation poses and dataset initial-state means (training poses ◆, others ●).

    The PCA is fitted on the first frames of the --dataset datasets, or without them on the poses of the first
    pose file; poses of further files (e.g. from `poses augment`) are projected, not fitted.
    """
    from handprior.poses.initial_states import dataset_first_frames
    from handprior.poses.pca_map import pose_map, save_pose_map

    with input_errors():
        check_outputs([Output("--out", out_path), derived("--out", out_path, ".json")],
                      [*(Input("POSES", p) for p in poses_files), *(Input("--dataset", d) for d in dataset or [])])
        files = [_load(path) for path in poses_files]
        poses = PoseSet()
        for path, pose_set in zip(poses_files, files):
            for pose in pose_set.values():
                if pose.name in poses:
                    raise InputError(f"{path}: pose {pose.name!r} is also in an earlier pose file")
                poses.add(pose)
        datasets = list(dataset or [])
        # Without datasets the fit uses the first file only, as `poses augment --poses` does, so that poses from
        # further files (e.g. augmentation poses) are projected into the same space they were made in.
        fit, fit_on = _fit(files[0], poses_files[0], datasets, arms_only)
        names = None if training_poses is None else [n.strip() for n in training_poses.split(",") if n.strip()]
        if names == []:
            raise InputError(f"--training-poses {training_poses!r} names nothing; give comma-separated pose names")
        for name in names or []:
            _pose(poses, name, poses_files[0])
        starts = dataset_first_frames(datasets)
        means = {label: states.mean(axis=0) for label, states in starts.items()}
        space = "14 arm joints" if arms_only else "28 joints"
        if datasets:
            title = f"PCA ({space}) of training initial states: {fit.n_samples} first frames of {', '.join(means)}"
        else:
            title = f"PCA ({space}) fitted on the pose set itself ({fit.n_samples} poses; no --dataset given)"
        png, json_path = save_pose_map(pose_map(poses, fit, fit_on, means, names, starts), out_path, title)
    _say(f"wrote {png} and {json_path}")


# -- render -----------------------------------------------------------------------------------------------------


@poses_app.command()
def render(
    poses_file: Path = typer.Argument(..., metavar="POSES", help="Pose file."),
    select: Optional[str] = typer.Option(None, help="Comma-separated pose names (default: all)."),
    size: int = typer.Option(256, min=32, max=MAX_IMAGE_SIDE, help="Picture height and width per pose, pixels."),
    out_path: Path = typer.Option(Path("poses.png"), "--out", help="PNG to write (the paper's Fig. 1 grid)."),
) -> None:
    """A labelled grid of the poses rendered from one fixed viewpoint (the paper's Fig. 1), as a PNG."""
    from handprior.sim.pose_grid import pose_grid_png

    with input_errors():
        check_outputs([Output("--out", out_path)], [Input("POSES", poses_file)])
        poses = _load(poses_file)
        names = [n.strip() for n in select.split(",") if n.strip()] if select is not None else list(poses)
        if not names:
            raise InputError(f"--select {select!r} names nothing; give comma-separated pose names")
        chosen = {name: _pose(poses, name, poses_file).values for name in names}
        png = pose_grid_png(chosen, size, f"{len(chosen)} start poses of {poses_file.name}")
        fileio.write_bytes(out_path, png)
    _say(f"wrote {out_path}")


# -- swap -------------------------------------------------------------------------------------------------------


@poses_app.command()
def swap(
    base: str = typer.Option(..., help="Base pose A (the swap changes a copy of it)."),
    source: str = typer.Option(..., help="Source pose B (the joint values come from it)."),
    joints: str = typer.Option(
        "auto", help="auto (the --k most divergent joints of the most divergent arm), or names: R3,R5 or "
        "right_elbow_joint,right_wrist_pitch_joint."
    ),
    k: int = typer.Option(2, min=1, help="How many joints (with --joints auto, and for --control)."),
    control: bool = typer.Option(False, help="Also the control: swap the k least divergent joints of that arm."),
    both_directions: bool = typer.Option(False, help="Also B ← A with the same joints."),
    poses_file: Path = typer.Option(..., "--poses", help="Pose file holding A and B."),
    out_path: Path = typer.Option(Path("swaps.json"), "--out", help="Pose file to write: A, B and the swap poses."),
) -> None:
    """Joint-swap counterfactuals: copy the most divergent joints of B into A (extended if infeasible)."""
    from handprior.interventions.pose_swap import swap_poses
    from handprior.poses.divergence import divergence, most_divergent_arm

    with input_errors():
        check_outputs([Output("--out", out_path)], [Input("--poses", poses_file)])
        poses = _load(poses_file)
        a, b = _pose(poses, base, poses_file), _pose(poses, source, poses_file)
        chosen = _parse_joints(joints)
        simulator = _simulator()
        results = swap_poses(a, b, k, chosen, control, both_directions, simulator.problems)
        d = divergence(a.values, b.values)
        side = most_divergent_arm(a.values, b.values)
        table = Table(title=f"|{base} − {source}|, radians", title_justify="left")
        for side_name in ("left", "right"):
            table.add_column(f"{side_name} arm" + (" (most divergent)" if side_name == side else ""))
        for j in range(7):
            left, right = group_indices("left", "arm")[j], group_indices("right", "arm")[j]
            table.add_row(*(f"{short_name(i)} {JOINT_NAMES[i].removesuffix('_joint')}: {d[i]:.3f}"
                            for i in (left, right)))
        out.print(table)
        for pose in results:
            note = " (extended: the requested swap was infeasible)" if pose.provenance["extended"] else ""
            kind = "control" if pose.provenance["control"] else "intervention"
            _say(f"{kind}: {pose.name}{note}")
        _write(PoseSet([a, b, *results]), out_path)


# -- augment ----------------------------------------------------------------------------------------------------


@poses_app.command()
def augment(
    around: str = typer.Option(..., help="The pose to augment around."),
    pc: int = typer.Option(1, min=1, help="Principal component (1-based)."),
    delta: Optional[float] = typer.Option(
        None, help="Step in radians along the component (default: half the std of the fitted states along it)."
    ),
    n: int = typer.Option(1, min=1, help="Poses per side: ±δ, ±2δ, … ±nδ."),
    poses_file: Path = typer.Option(..., "--poses", help="Pose file holding the pose."),
    dataset: Optional[List[Path]] = typer.Option(
        None, help="Training dataset(s) to fit the PCA on, as for `poses pca` (default: the pose set itself)."
    ),
    arms_only: bool = typer.Option(False, help="Fit on the 14 arm joints (hands stay as they are)."),
    out_path: Path = typer.Option(Path("poses_aug.json"), "--out", help="Pose file of the new collection poses."),
) -> None:
    """Collection poses on either side of a pose along a principal component, for `handprior collect`."""
    from handprior.poses.augment import augmentation_poses

    with input_errors():
        check_outputs([Output("--out", out_path)],
                      [Input("--poses", poses_file), *(Input("--dataset", d) for d in dataset or [])])
        poses = _load(poses_file)
        center = _pose(poses, around, poses_file)
        if delta is not None and not delta > 0:
            raise InputError(f"--delta {delta:g}: the step along the component must be positive, radians")
        fit, fit_on = _fit(poses, poses_file, list(dataset or []), arms_only)
        results = augmentation_poses(center, fit, fit_on, pc, delta, n, _simulator().problems)
        for pose in results:
            p = pose.provenance
            note = f" (shrunk from {abs(p['step']) * p['delta']:.3f})" if p["shrunk"] else ""
            _say(f"{pose.name}: {p['offset']:+.3f} rad along PC{pc}{note}")
        _write(PoseSet(results), out_path)


# -- mirror -----------------------------------------------------------------------------------------------------


@poses_app.command()
def mirror(
    name: str = typer.Argument(..., help="The pose to mirror."),
    poses_file: Path = typer.Option(..., "--poses", help="Pose file holding the pose."),
    out_path: Path = typer.Option(Path("mirrored.json"), "--out", help="Pose file to write: the pose and its mirror."),
) -> None:
    """The left↔right mirror image of a pose (Embodiment.mirror), for symmetric counterfactuals."""
    from handprior.embodiment import load_embodiment

    with input_errors():
        check_outputs([Output("--out", out_path)], [Input("--poses", poses_file)])
        poses = _load(poses_file)
        pose = _pose(poses, name, poses_file)
        mirrored = Pose(f"{name}+mirror", load_embodiment().mirror(pose.values), {"method": "mirror", "base": name})
        _write(PoseSet([pose, mirrored]), out_path)


# -- risk -------------------------------------------------------------------------------------------------------


@poses_app.command()
def risk(
    poses_files: Optional[List[Path]] = typer.Argument(None, metavar="[POSES...]", help="Poses to predict a risk for."),
    dataset: Optional[List[Path]] = typer.Option(None, help="Training dataset (repeatable): its first frames are "
                                                 "the support."),
    initial_states: Optional[Path] = typer.Option(None, help="Or a handprior.initial_states/1 file (`poses build "
                                                  "--inputs-out`): its 'training' role is the support."),
    run: List[Path] = typer.Option(..., help="RUN_DIR (repeatable) whose episodes the risk model is fitted on."),
    policy: Optional[List[str]] = typer.Option(None, help="Use only these policies' episodes (repeatable)."),
    held_out: Optional[List[Path]] = typer.Option(None, help="RUN_DIR of held-out poses (e.g. a sweep's) to test "
                                                  "the fit on (repeatable)."),
    distance: str = typer.Option("mahalanobis", help="Distance the fit uses: mahalanobis or knn."),
    k: int = typer.Option(5, min=1, help="Neighbours of the kNN distance."),
    out_path: Path = typer.Option(Path("risk.json"), "--out", help="Result (handprior.risk/1); the plot goes beside "
                                  "it (.png)."),
    as_json: bool = typer.Option(False, "--json", help="Print only the result document on stdout."),
    window: str = typer.Option(MetricParams.DEFAULT_WINDOW, "--window", help=WINDOW_HELP, callback=check_window),
) -> None:
    """Distance of start poses to the training initial states, and a logistic risk of failure fitted on runs.

    Distances (arm joints): Mahalanobis with Ledoit–Wolf shrinkage, and the mean distance to the k nearest training
    first frames. The fit: P(success) = σ(a + b·d) over the runs' ok full-observation episodes; beside it Spearman's ρ
    of per-pose success and |H_prior| against each distance. A new pose gets its risk without rollouts.
    """
    import json

    from handprior.evaluation.store import is_run_dir
    from handprior.poses.initial_states import load_initial_states, read_initial_states
    from handprior.poses.support import TrainingSupport, risk_document
    from handprior.poses.support_plot import save_risk_plot

    with input_errors():
        check_outputs([Output("--out", out_path), derived("--out", out_path, ".png")],
                      [*(Input("POSES", p) for p in poses_files or []), *(Input("--dataset", d) for d in dataset or []),
                       Input("--initial-states", initial_states) if initial_states else None,
                       *(Input("--run", r) for r in run), *(Input("--held-out", r) for r in held_out or [])])
        for path in [*run, *(held_out or [])]:
            if not is_run_dir(path):
                raise InputError(f"{path}: not a RUN_DIR (no manifest.json or episodes/)")
        if bool(dataset) == (initial_states is not None):
            raise InputError("give the training support as --dataset DIR (repeatable) or --initial-states FILE")
        if dataset:
            states = read_initial_states(dataset).states
        else:
            roles = load_initial_states(initial_states)
            if "training" not in roles:
                raise InputError(f"{initial_states}: no 'training' role (it has {', '.join(roles)})")
            states = roles["training"].states
        support = TrainingSupport.fit(states, k)
        outcomes, held = _outcomes(run, held_out or [], list(policy) if policy else None)
        predict = {}
        for path in poses_files or []:
            for name, values in _load(path).values_by_name().items():
                predict[name] = values
        h_priors, window_steps = _h_priors(run, window)
        doc = risk_document(support, outcomes, h_priors, distance, predict, held)
        doc["window"] = window_steps
        doc["support"]["source"] = [str(d) for d in dataset] if dataset else f"{initial_states}: training"
        doc["runs"] = [str(r) for r in run]
        doc["held_out_runs"] = [str(r) for r in held_out or []]
        fileio.write_json(out_path, doc, indent=1)
        png = save_risk_plot(doc, out_path.with_suffix(".png"))
    if as_json:
        print(json.dumps(doc))
        err.print(f"wrote {out_path} and {png}", highlight=False, soft_wrap=True)
        return
    fit = doc["fit"]
    slope = "none (one outcome only)" if fit["slope"] is None else f"{fit['slope']:+.4f}"
    _say(f"fit on {fit['n_episodes']} episodes at {fit['n_poses']} start poses: P(success) = σ({fit['intercept']:+.3f} "
         f"+ slope·d_{distance}), slope {slope}")
    table = Table(title="risk of failure, predicted without rollouts", title_justify="left")
    for column in ("pose", "mahalanobis", "knn (rad)", "risk"):
        table.add_column(column)
    for p in doc["predictions"]:
        table.add_row(p["pose"], f"{p['mahalanobis']:.2f}", f"{p['knn']:.3f}", f"{p['risk']:.2f}")
    out.print(table)
    _say(f"wrote {out_path} and {png}")


def _outcomes(runs: list[Path], held_out: list[Path], names: list[str] | None):
    """The start outcomes of ``runs`` and of ``held_out`` (``None`` without), of the ``names`` policies only (all
    when ``None``); a name the runs do not have is refused, naming those they have."""
    from handprior.evaluation.store import read_episodes
    from handprior.poses.support import StartOutcomes

    episodes = {p: read_episodes(p).to_pydict() for p in [*runs, *held_out]}
    present = sorted({name for table in episodes.values() for name in table["policy"]})
    unknown = [name for name in names or [] if name not in present]
    if unknown:
        raise InputError(f"--policy {', '.join(unknown)}: no episodes of it in the runs (they have "
                         f"{', '.join(present) or 'no episodes'})")
    outcomes = StartOutcomes.concatenate([StartOutcomes.from_episodes(episodes[p], names) for p in runs])
    if not held_out:
        return outcomes, None
    return outcomes, StartOutcomes.concatenate([StartOutcomes.from_episodes(episodes[p], names) for p in held_out])


def _h_priors(runs: list[Path], window: str) -> tuple[dict[tuple[str, str], float], int]:
    """H_prior over ``window`` per (policy, start pose) of the runs' cells (a pose intervention is its own start
    pose), σ pooled over the runs as ``handprior report RUN...`` pools it; and the window in steps."""
    from handprior.sources import load_sources

    result = load_sources(list(runs)).metrics(window)
    h_priors = {(c.policy, c.pose if c.condition == NO_CONDITION else c.condition): c.stats.h_prior
                for c in result.cells}
    return h_priors, result.params.window
