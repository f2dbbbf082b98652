"""Diagnosis and next steps, computed from the findings: per policy the poses where it fails (success and interval),
why (a hand prior: a residual bias the first hand follows; an activity bias the hand does not follow; or something
else, then the stage failures stop at), the joints that drive its early hand choice (the sensitivity results) and
the commands that would test the remedy, sized by :func:`handprior.metrics.power.plan_success` for the paper's
effect. Each statement links to the finding it rests on; where none is supported it says what n would be needed.

A weak pose is a pose of a policy whose pose dependence is supported and whose success interval (Wilson 95 %) lies
wholly below the policy's mean success: the family-wise test says the poses differ, the interval says which.
"""

from __future__ import annotations

import math
import re
from collections import Counter

from handprior.metrics.power import plan_success
from handprior.report import html
from handprior.report.context import Context
from handprior.report.evidence import PAPER_BIAS_POSE
from handprior.report.finding_index import anchor, effect_text, interval_text, undecided_text
from handprior.report.findings import Finding
from handprior.report.verdicts import FINDINGS, SUPPORTED
from handprior.vocabulary import APPLE_LOCATIONS, NO_CONDITION, OK

TITLE = "Diagnosis and next steps"
HAND_PRIOR, ACTIVITY_BIAS, OTHER = "hand prior", "activity bias without a hand bias", "other"
AUGMENT_DEMOS = 19
"""Demonstrations per augmentation pose and apple side: as many as each diversified pose has in the paper's
dataset (304 episodes over 8 poses × left/right)."""
_AT = re.compile(r"\(at ([^)]+)\)")


def section(c: Context) -> html.Section:
    policies = c.cells.policies()
    if not policies:
        return html.Section("diagnosis", TITLE, html.missing("No full-observation episode."), {"policies": []},
                            available=False)
    diagnoses = [_diagnose(c, p) for p in policies]
    supported = any(d["weak_poses"] or d["biases"] for d in diagnoses)
    body = html.paragraph("Computed from the findings below (each statement links to its row in “Findings at a "
                          "glance”). A weak pose: the policy's pose dependence is supported and the pose's success "
                          "interval lies below the policy's mean. Commands: POSES.json is the evaluation's pose file, "
                          "DATA the policy's training datasets.", "note")
    if not supported:
        body += html.paragraph("Nothing is supported: no policy has a supported pose-dependent failure or hand bias. "
                               "The n each test would need for the paper's effect is given per policy.", "missing")
    for d in diagnoses:
        body += html.heading(d["policy"]) + html.bullet_list(d.pop("html"), "diagnosis")
    return html.Section("diagnosis", TITLE, body, {"supported": supported, "policies": diagnoses})


def _find(c: Context, finding_id: str, policy: str) -> Finding | None:
    return next((f for f in c.findings if f.id == finding_id and f.subject == policy), None)


def _link(f: Finding, text: str) -> str:
    return f'<a href="#{anchor(f)}">{html.escape(text)}</a> <span class="verdict {f.verdict}">{f.verdict}</span>'


def _diagnose(c: Context, policy: str) -> dict:
    items, weak, biases = [], [], []
    dependence = _find(c, "pose_dependence", policy)
    if dependence is not None and dependence.verdict == SUPPORTED:
        mean = c.matrix.policy_average.get(policy)
        for pose in c.cells.poses():
            stats = c.cells.get(policy, pose)
            if stats is None or mean is None or not int(stats.success.n) or stats.success.ci95[1] >= mean.value:
                continue
            weak.append(_weak_pose(c, policy, pose, dependence, float(mean.value), items))
        if not weak:
            items.append(_link(dependence, "pose dependence") + html.escape(
                " is supported, but no single pose's success interval lies below the mean: the poses differ "
                "without one standing out."))
    elif dependence is not None:
        items.append(_link(dependence, "pose dependence") + html.escape(
            f": no pose-dependent failure is supported ({undecided_text(dependence) or dependence.verdict})."))
    for finding_id in ("teleop_default_bias", "residual_bias"):
        # teleop_default_bias is a recipe finding: its subject is the recipe the checkpoint was trained by.
        f = _find(c, finding_id, c.study.recipe_of(policy) if finding_id == "teleop_default_bias" else policy)
        if f is None:
            continue
        if f.verdict != SUPPORTED:
            items.append(_link(f, FINDINGS[f.id].topic) + html.escape(
                f": not supported ({undecided_text(f) or f.verdict})."))
            continue
        pose = PAPER_BIAS_POSE if finding_id == "teleop_default_bias" else _bias_pose(c, policy, f)
        if pose is None or any(b["pose"] == pose for b in biases):
            continue
        bias = _bias(c, policy, pose)
        biases.append({"pose": pose, "finding": anchor(f), **bias})
        topic = FINDINGS[f.id].topic
        items.append(_link(f, topic if pose in topic else f"{topic} at {pose}") + html.escape(f": {bias['text']}."))
    joints = _joints(c, policy)
    if joints:
        items.append('<a href="#sensitivity">pose sensitivity</a>' + html.escape(
            f": the early hand choice at {joints['pose']} moves most with " + ", ".join(
                f"{j['short']} (∂H/∂q {j['dH']:+.2f} per rad)" for j in joints["top"]) + "."))
    return {"policy": policy, "weak_poses": weak, "biases": biases, "joints": joints,
            "pose_dependence": None if dependence is None else dependence.verdict, "html": items}


def _weak_pose(c: Context, policy: str, pose: str, dependence: Finding, mean: float, items: list[str]) -> dict:
    stats = c.cells.get(policy, pose)
    lo, hi = stats.success.ci95
    bias = _bias(c, policy, pose)
    cause = bias["cause"]
    if cause == OTHER:
        stage, k, n = _failure_stage(c, policy, pose)
        why = f"no residual bias at this pose ({bias['text']}); {k} of {n} failures stop at {stage}" if n else \
            f"no residual bias at this pose ({bias['text']})"
    else:
        stage, why = None, bias["text"]
    commands, plan = _remedy(c, policy, pose, float(stats.success.value))
    script = " && \\\n  ".join(commands)
    items.append(_link(dependence, f"fails at {pose}") + html.escape(
        f": success {stats.success.k}/{stats.success.n} = {100 * stats.success.value:.0f} % [{100 * lo:.0f}, "
        f"{100 * hi:.0f}] against its mean {100 * mean:.0f} %. Why: {cause} — {why}. Remedy to test: targeted "
        f"augmentation around {pose}, then {plan['needed']} pairs ({plan['per_pose_side']} episodes per apple "
        f"location) detect the paper's +{100 * plan['difference']:.0f} points with 80 % power:")
              + f'<pre class="commands">{html.escape(script)}</pre>')
    return {"pose": pose, "success": stats.success.as_json(), "cause": cause, "failure_stage": stage, **bias,
            "commands": commands, "plan": plan}


def _bias_pose(c: Context, policy: str, f: Finding) -> str | None:
    match = _AT.search(f.text)
    if match and c.cells.get(policy, match.group(1)):
        return match.group(1)
    scored = [(abs(s.h_prior), pose) for pose in c.cells.poses() if (s := c.cells.get(policy, pose))
              and math.isfinite(s.h_prior)]
    return max(scored)[1] if scored else None


def _bias(c: Context, policy: str, pose: str) -> dict:
    """Whether the cell carries a residual bias (H_prior's 95 % interval excludes 0) and whether the first hand
    follows it (the bias hand's rate on the other side's targets: Wilson interval above one half)."""
    s = c.cells.get(policy, pose)
    h, (lo, hi) = s.h_prior, s.h_prior_ci95
    h_text = f"H_prior {effect_text(h, 'H')} {interval_text((lo, hi), 'H')}"
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo <= 0 <= hi:
        return {"cause": OTHER, "h_prior": h, "h_prior_ci95": [lo, hi], "bias_hand": None, "text": h_text}
    right = h > 0
    rate = s.right_hand_left_target if right else s.left_hand_right_target
    label = "right hand on left-target episodes" if right else "left hand on right-target episodes"
    follows = int(rate.n) > 0 and rate.ci95[0] > 0.5
    cause = HAND_PRIOR if follows else ACTIVITY_BIAS
    hand = f"{label} {rate.k}/{rate.n}"
    text = (f"{h_text} and the first hand follows it ({hand})" if follows else
            f"{h_text} but the first hand does not follow it ({hand})")
    return {"cause": cause, "h_prior": h, "h_prior_ci95": [lo, hi], "bias_hand": rate.as_json(), "text": text}


def _failure_stage(c: Context, policy: str, pose: str) -> tuple[str | None, int, int]:
    """The stage most failed episodes of the cell stop at: (stage, its count, failures)."""
    stages = Counter(e.stage for run in c.runs for e in run.episodes
                     if (e.policy, e.pose, e.condition) == (policy, pose, NO_CONDITION)
                     and e.status == OK and e.full_observation and not e.success)
    if not stages:
        return None, 0, 0
    stage, k = stages.most_common(1)[0]
    return stage, k, sum(stages.values())


def _remedy(c: Context, policy: str, pose: str, baseline: float) -> tuple[list[str], dict]:
    spec = FINDINGS["augmentation"]
    difference = min(spec.paper_effect, 0.95 - baseline)
    plan = plan_success(difference, baseline, poses=1, sides=len(APPLE_LOCATIONS))
    policy_spec = next((run.manifest.get("policies", {}).get(policy, {}).get("spec") for run in c.runs
                        if policy in run.manifest.get("policies", {})), None) or "SPEC"
    tag = f"{policy}_aug_{pose}"
    commands = [
        f"handprior poses augment --around {pose} --pc 1 --arms-only --poses POSES.json --dataset DATA "
        f"--out aug_{pose}.json",
        f"handprior collect --poses aug_{pose}.json --locations left,right --episodes {AUGMENT_DEMOS} "
        f"--out data/aug_{pose}",
        f"handprior train --dataset DATA --dataset data/aug_{pose} --out checkpoints/{tag}",
        f"handprior eval --policy before={policy_spec} --policy after=builtin:checkpoints/{tag} --poses POSES.json "
        f"--select {pose} --episodes {plan.per_pose_side} --out runs/{tag}",
    ]
    return commands, {"difference": difference, "baseline": baseline, "needed": plan.needed,
                      "per_pose_side": plan.per_pose_side, "units": plan.units, "assumptions": plan.assumptions}


def _joints(c: Context, policy: str) -> dict | None:
    """The top-3 joints of the open-loop sensitivity results (ranked by |∂H/∂q|) when they are this policy's."""
    built = c.built.get("sensitivity")
    open_loop = built.data.get("open_loop") if built is not None else None
    if not open_loop or open_loop.get("policy") != policy:
        return None
    top = [{"short": j["short"], "joint": j["joint"], "dH": j["dH"]} for j in open_loop["joints"][:3]
           if j.get("dH") is not None]
    return {"pose": open_loop["pose"], "top": top}
